#!/usr/bin/env bash
# Lint (ruff) and the whole pytest suite: pure-Python unit tests of every package and the rclpy
# integration tests. Exits non-zero on any failure.
set -uo pipefail

usage() {
  cat <<'USAGE'
Usage: scripts/test.sh [--no-lint] [--long] [PYTEST_ARGS...]

Runs `ruff check` and `ruff format --check`, then pytest over
ros2_ws/src/*/test and tests/. Tests marked `long` (the 60 s walking runs, minutes each) run
only with --long. The 15 slowest tests are listed at the end. Extra arguments
go to pytest (e.g. -k hlip, -x, -m "not ros").
Needs a set-up tree (scripts/setup.sh). Integration tests start nodes, each test on its own
ROS_DOMAIN_ID, and stop every process they start.
USAGE
}

LINT=1
LONG=0
ARGS=()
for arg in "$@"; do
  case "$arg" in
    -h|--help) usage; exit 0 ;;
    --no-lint) LINT=0 ;;
    --long) LONG=1 ;;
    *) ARGS+=("$arg") ;;
  esac
done

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh" || exit 1
export ROS_HOME="$ROOT/.ros/test" ROS_LOG_DIR="$ROOT/.ros/test/log"
mkdir -p "$ROS_LOG_DIR"

status=0
if [ "$LINT" = 1 ]; then
  echo "[test] ruff check"
  ruff check . || status=1
  echo "[test] ruff format --check"
  ruff format --check . || status=1
fi
echo "[test] pytest"
MARK=()
[ "$LONG" = 0 ] && MARK=(-m "not long")
python -m pytest --durations=15 "${MARK[@]}" "${ARGS[@]}"
rc=$?
if [ $rc -eq 5 ]; then
  echo "[test] pytest collected no tests: that is a failure" >&2
fi
[ $rc -ne 0 ] && status=1
exit $status
