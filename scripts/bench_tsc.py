#!/usr/bin/env python3
"""TSC time split and closed-loop RTF, one process (downstep_tools.tsc_bench); see --help."""

import sys

from downstep_tools.tsc_bench import main

if __name__ == '__main__':
    sys.exit(main())
