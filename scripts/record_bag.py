#!/usr/bin/env python3
"""Record the graph's topics into an MCAP bag (downstep_tools.bags.recorder_node)."""

import sys

from downstep_tools.bags.recorder_node import main

if __name__ == '__main__':
    sys.exit(main())
