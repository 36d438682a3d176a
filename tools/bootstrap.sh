#!/usr/bin/env bash
# Create the virtual environment of one ROS 2 distribution at the repository root and install
# robot_2r with everything it needs: .venv for Jazzy (LTS, the default), .venv-kilted for
# ROS_DISTRO=kilted. With a system ROS 2 sourced (ROS_DISTRO set and its rclpy importable by
# python3), the venv sees the system site-packages and uses that rclpy; otherwise the wheels
# of the distribution are installed from the package index (requirements-ros.txt,
# requirements-ros-kilted.txt). Any other ROS_DISTRO stops here with one line. Each step
# says what it installs; a failing pip stops the bootstrap with its own output and exit 1.
set -euo pipefail
cd "$(dirname "$0")/.."
DISTRO=${ROS_DISTRO:-jazzy}
case "$DISTRO" in
  jazzy)  VENV=${VENV:-.venv}; ROS_REQUIREMENTS=requirements-ros.txt; SUPPORT='LTS, to May 2029' ;;
  kilted) VENV=${VENV:-.venv-kilted}; ROS_REQUIREMENTS=requirements-ros-kilted.txt; SUPPORT='to December 2026' ;;
  *) echo "bootstrap: ROS_DISTRO=$DISTRO is not supported: robot_2r runs on ROS 2 jazzy (LTS, to May 2029, the default) and kilted (to December 2026)" >&2; exit 2 ;;
esac
PY=${PYTHON:-python3}
system_ros=0
if [ -n "${ROS_DISTRO:-}" ] && "$PY" -c 'import rclpy' >/dev/null 2>&1; then
  system_ros=1
fi
echo "bootstrap: ROS 2 $DISTRO ($SUPPORT) in $VENV; ROS_DISTRO=$([ "$DISTRO" = jazzy ] && echo kilted || echo jazzy) selects the other"
if [ ! -x "$VENV/bin/python" ]; then
  if [ "$system_ros" = 1 ]; then
    echo "bootstrap: using the sourced ROS 2 $ROS_DISTRO rclpy"
    "$PY" -m venv --system-site-packages "$VENV"
  else
    "$PY" -m venv "$VENV"
  fi
fi
LOG=$(mktemp)
trap 'rm -f "$LOG"' EXIT
pip_install() {   # pip_install WHAT ARGS...: one line saying WHAT, pip's output only if it fails
  local what=$1; shift
  echo "bootstrap: installing $what"
  if ! "$VENV/bin/python" -m pip install --disable-pip-version-check -q "$@" >"$LOG" 2>&1; then
    grep -v "^WARNING: Location" "$LOG" >&2 || true
    echo "bootstrap: pip failed installing $what into $VENV (output above)" >&2
    exit 1
  fi
}
if [ "$system_ros" = 0 ]; then
  pip_install "the ROS 2 $DISTRO wheels ($ROS_REQUIREMENTS: rclpy, Fast DDS, the message packages; about a minute)" -r "$ROS_REQUIREMENTS"
fi
pip_install "the Python dependencies (requirements.txt: numpy, scipy, rosbags, Dask, pytest, ...)" -r requirements.txt
pip_install "robot_2r itself (editable)" -e . --no-deps
# Fail here, not in the first test, if the middleware or a message package is missing.
"$VENV/bin/python" -c 'import rclpy, sensor_msgs.msg, geometry_msgs.msg, rosgraph_msgs.msg, visualization_msgs.msg, rosbags, robot_2r' \
  || { echo "bootstrap: the environment in $VENV is incomplete" >&2; exit 1; }
touch "$VENV/.installed"
echo "bootstrap: $VENV is ready"
