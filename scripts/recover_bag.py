#!/usr/bin/env python3
"""Rebuild an MCAP bag whose recorder died into a valid indexed MCAP
(downstep_tools.bags.recover_cli); see --help."""

import sys

from downstep_tools.bags.recover_cli import main

if __name__ == '__main__':
    sys.exit(main())
