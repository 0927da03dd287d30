#!/usr/bin/env python3
"""Copy an MCAP bag without some topics (downstep_tools.trim); see --help."""

import sys

from downstep_tools.trim import main

if __name__ == '__main__':
    sys.exit(main())
