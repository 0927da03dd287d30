#!/usr/bin/env bash
# Republish an MCAP bag through rclpy: scripts/replay_bag.sh BAG [--rate R] [--topics ...] [--loop]
# Sources scripts/env.sh (ROS_DOMAIN_ID etc. from the caller are kept). --help for all options.
set -eo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/replay_bag.py" "$@"
