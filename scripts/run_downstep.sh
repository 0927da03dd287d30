#!/usr/bin/env bash
# The main job: Cassie walks over a (planned or unplanned) downstep through the ROS 2 graph,
# recorded to MCAP, with a JSON summary. Sets the project up first if the workspace is not built.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

for arg in "$@"; do
  if [ "$arg" = "-h" ] || [ "$arg" = "--help" ]; then
    if [ -x "$ROOT/.venv/bin/python" ] && [ -f "$ROOT/ros2_ws/install/setup.bash" ]; then
      # shellcheck disable=SC1091
      source "$ROOT/scripts/env.sh"  # the workspace's packages (downstep_tools) on the path
      exec python "$ROOT/scripts/run_downstep.py" --help
    fi
    echo "Usage: scripts/run_downstep.sh [--scenario flat|planned|unplanned] [--height H] [--speed V]"
    echo "       [--duration S] [--at T] [--length L] [--bag PATH] [--realtime] [--no-force-embedding]"
    echo "(run scripts/setup.sh for the full help)"
    exit 0
  fi
done

if [ ! -f "$ROOT/ros2_ws/install/setup.bash" ] || [ ! -x "$ROOT/.venv/bin/python" ]; then
  echo "[run_downstep] the workspace is not set up: running scripts/setup.sh first"
  "$ROOT/scripts/setup.sh"
fi
# env.sh sets ROS_DOMAIN_ID=42 when it is unset: a run told no domain leases a free one instead
_ds_domain_given="${ROS_DOMAIN_ID+yes}"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
[ -n "$_ds_domain_given" ] || unset ROS_DOMAIN_ID
exec python "$ROOT/scripts/run_downstep.py" "$@"
