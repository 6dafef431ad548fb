#!/usr/bin/env bash
# Build the interfaces that have no wheel (control_msgs, tf2_msgs, franka_msgs, and our own
# craft_msgs) into the venv with plain cmake and the rosidl generators from PyPI: no colcon, no
# system ROS.
# Usage: interfaces/build.sh VENV [PACKAGE...]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$(cd "$1" && pwd)"
shift
packages=("$@")
[ ${#packages[@]} -gt 0 ] || packages=(control_msgs tf2_msgs franka_msgs craft_msgs)
build="$here/../build/interfaces"
for pkg in "${packages[@]}"; do
  log="$build/$pkg.log"
  mkdir -p "$build/$pkg"
  echo "interfaces: building $pkg (log: build/interfaces/$pkg.log)"
  if ! { AMENT_PREFIX_PATH="$venv" cmake -S "$here/$pkg" -B "$build/$pkg" \
          -DCMAKE_PREFIX_PATH="$venv" -DCMAKE_INSTALL_PREFIX="$venv" \
          -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF \
       && cmake --build "$build/$pkg" -j "$(nproc)" \
       && cmake --install "$build/$pkg"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "interfaces: building $pkg failed; the whole log is build/interfaces/$pkg.log" >&2
    exit 1
  fi
done
