#!/usr/bin/env python3
"""Real-time factor of the lockstep graph (downstep_tools.loop_bench); see --help."""

import sys

from downstep_tools.loop_bench import main

if __name__ == '__main__':
    sys.exit(main())
