#!/usr/bin/env bash
# Create the virtual environment of one ROS 2 distribution at the repository root and install
# robot_2r with everything it needs: .venv for Kilted (the default), .venv-jazzy for
# ROS_DISTRO=jazzy. With a system ROS 2 sourced (ROS_DISTRO set and its rclpy importable by
# python3), the venv sees the system site-packages and uses that rclpy; otherwise the wheels
# of the distribution are installed from the package index (requirements-ros.txt,
# requirements-ros-jazzy.txt). Any other ROS_DISTRO stops here with one line.
set -euo pipefail
cd "$(dirname "$0")/.."
DISTRO=${ROS_DISTRO:-kilted}
case "$DISTRO" in
  kilted) VENV=${VENV:-.venv}; ROS_REQUIREMENTS=requirements-ros.txt ;;
  jazzy)  VENV=${VENV:-.venv-jazzy}; ROS_REQUIREMENTS=requirements-ros-jazzy.txt ;;
  *) echo "bootstrap: ROS_DISTRO=$DISTRO is not supported: robot_2r runs on ROS 2 jazzy (LTS, to May 2029) and kilted (to December 2026)" >&2; exit 2 ;;
esac
PY=${PYTHON:-python3}
system_ros=0
if [ -n "${ROS_DISTRO:-}" ] && "$PY" -c 'import rclpy' >/dev/null 2>&1; then
  system_ros=1
fi
if [ ! -x "$VENV/bin/python" ]; then
  if [ "$system_ros" = 1 ]; then
    echo "bootstrap: using the sourced ROS 2 $ROS_DISTRO rclpy"
    "$PY" -m venv --system-site-packages "$VENV"
  else
    "$PY" -m venv "$VENV"
  fi
fi
pip_install() { "$VENV/bin/python" -m pip install --disable-pip-version-check -q "$@" 2>&1 | grep -v "^WARNING: Location" || true; }
if [ "$system_ros" = 0 ]; then
  pip_install -r "$ROS_REQUIREMENTS"
fi
pip_install -r requirements.txt
pip_install -e . --no-deps
# Fail here, not in the first test, if the middleware or a message package is missing.
"$VENV/bin/python" -c 'import rclpy, sensor_msgs.msg, geometry_msgs.msg, rosgraph_msgs.msg, visualization_msgs.msg, rosbags, robot_2r' \
  || { echo "bootstrap: the environment in $VENV is incomplete" >&2; exit 1; }
touch "$VENV/.installed"
