#!/usr/bin/env python3
"""Republish an MCAP bag through rclpy (downstep_tools.bags.replay_node)."""

import sys

from downstep_tools.bags.replay_node import main

if __name__ == '__main__':
    sys.exit(main())
