#!/usr/bin/env python3
"""Planned against unplanned downsteps from bags (downstep_tools.compare); see --help."""

import sys

from downstep_tools.compare import main

if __name__ == '__main__':
    sys.exit(main())
