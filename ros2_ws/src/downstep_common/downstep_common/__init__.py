"""Shared contracts of the downstep packages."""
