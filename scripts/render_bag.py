#!/usr/bin/env python3
"""Video and gait tiles of a run from its MCAP bag, rendered offscreen (downstep_tools.render);
see --help."""

import sys

from downstep_tools.render import main

if __name__ == '__main__':
    sys.exit(main())
