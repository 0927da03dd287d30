"""MCAP recording and replay of the graph, downstep injection."""
