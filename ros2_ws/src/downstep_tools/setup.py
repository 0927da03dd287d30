"""ament_python build; the metadata, data files and entry points are in setup.cfg."""

from setuptools import setup

setup()
