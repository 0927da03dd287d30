#!/usr/bin/env python3
"""What one 2 kHz message costs in rclpy over Fast DDS (downstep_tools.middleware_bench).

See --help.
"""

import sys

from downstep_tools.middleware_bench import main

if __name__ == '__main__':
    sys.exit(main())
