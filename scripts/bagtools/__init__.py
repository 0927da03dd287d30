"""Tools around the graph: MCAP recording and replay, downstep injection (see scripts/*.py)."""
