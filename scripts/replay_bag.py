#!/usr/bin/env python3
"""Republish an MCAP bag through rclpy (see --help); needs `source scripts/env.sh`."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))

from downstep_tools.bags.replay_node import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
