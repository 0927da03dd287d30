# Source me: `source scripts/env.sh`. Activates the venv, the colcon workspace, and an isolated
# DDS setting: discovery on this host only, and a ROS_DOMAIN_ID you may override.
_ds_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$_ds_root/.venv/bin/activate" ] || [ ! -f "$_ds_root/ros2_ws/install/setup.bash" ]; then
  echo "env.sh: the project is not set up; run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_ds_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup.bash warns that the venv prefix has no local_setup: harmless, silenced.
# It also reads unset variables, so relax `set -u` around it when the caller has it on.
case $- in *u*) _ds_nounset=1; set +u ;; *) _ds_nounset=0 ;; esac
# shellcheck disable=SC1091
source "$_ds_root/ros2_ws/install/setup.bash" 2>/dev/null
[ "$_ds_nounset" = 1 ] && set -u
unset _ds_nounset
export DOWNSTEP_ROOT="$_ds_root"
export DOWNSTEP_SHARED="${DOWNSTEP_SHARED:-$(cd "$_ds_root/.." && pwd)/shared}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_HOME="${ROS_HOME:-$_ds_root/.ros}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROS_HOME/log}"
unset _ds_root
