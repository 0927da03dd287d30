#!/usr/bin/env python3
"""The main job, run through scripts/run_downstep.sh (downstep_tools.run); see --help."""

import sys

from downstep_tools.run import main

if __name__ == '__main__':
    sys.exit(main())
