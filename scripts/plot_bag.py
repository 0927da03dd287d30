#!/usr/bin/env python3
"""The paper's Fig. 7/8 panels from a run's MCAP bag (downstep_tools.plots); see --help."""

import sys

from downstep_tools.plots import main

if __name__ == '__main__':
    sys.exit(main())
