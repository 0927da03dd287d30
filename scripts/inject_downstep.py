#!/usr/bin/env python3
"""Publish one DownstepEvent into a running graph (downstep_tools.inject); see --help."""

import sys

from downstep_tools.inject import main

if __name__ == '__main__':
    sys.exit(main())
