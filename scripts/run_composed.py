#!/usr/bin/env python3
"""Bridge, planner and controller in one process (downstep_tools.composed)."""

import sys

from downstep_tools.composed import main

if __name__ == '__main__':
    sys.exit(main())
