#!/usr/bin/env bash
# Creates (or updates) a Python 3.12 venv with the ROS 2 Kilted wheels (rclpy, Fast DDS, the
# standard messages, rosidl and colcon), builds the stork_msgs interface package (msg/) and the
# test fixture tactile_msgs (tests/ros/fixtures: tactile_toolbox's TactileState layout, for the
# node.tactile_type tests) into it, and prints how to source it. Idempotent: fast when everything is already there.
#
#   bash launch_scripts/setup_ros_env.sh        # venv in .venv-ros, build in target/ros
#   source target/ros/install/setup.bash        # (with `set +u` around it under `set -u`)
#
# Nothing here opens a DDS participant; where DDS must stay on loopback, processes that do run
# in a loopback-only network namespace (README, "Quick start with ROS").
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${STORK_ROS_VENV:-$ROOT/.venv-ros}
BUILD=${STORK_ROS_BUILD:-$ROOT/target/ros}

source scripts/python312.sh
find_python312() {
  python312 && return
  echo "error: ROS 2 Kilted's wheels need Python 3.12 (python3.12 on PATH or a pyenv 3.12)" >&2
  exit 1
}

PACKAGES=(ros-kilted-rclpy ros-kilted-rmw-fastrtps-cpp ros-kilted-std-msgs ros-kilted-sensor-msgs
  ros-kilted-std-srvs ros-kilted-diagnostic-msgs ros-kilted-lifecycle-msgs ros-kilted-action-msgs
  ros-kilted-visualization-msgs ros-kilted-rosidl-default-generators
  ros-kilted-ament-cmake ros-kilted-ament-package ros-kilted-ament-cmake-include-directories
  ros-kilted-rosidl-core-generators ros-kilted-ament-cmake-ros-core colcon-common-extensions
  cmake rosbags pytest)

[ -x "$VENV/bin/python" ] || "$(find_python312)" -m venv "$VENV"
PY="$VENV/bin/python"
if ! "$PY" -c 'import rclpy, rosbags, colcon_core, pytest, visualization_msgs, lifecycle_msgs, rclpy.action' >/dev/null 2>&1 || [ ! -x "$VENV/bin/cmake" ]; then
  echo "installing ROS 2 Kilted wheels into $VENV"
  "$PY" -m pip install --quiet --disable-pip-version-check "${PACKAGES[@]}"
fi

# The wheels' exported CMake files name include folders of the machine that built them:
# point them at this venv's Python and numpy include folders.
PYINC=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
NPINC=$("$PY" -c 'import numpy; print(numpy.get_include())')
grep -rlE '/opt/python/cp312-cp312/include/python3.12|[^ ;"]*site-packages/numpy/_core/include' \
  "$VENV/share" --include='*Export.cmake' 2>/dev/null | while read -r f; do
  sed -i -E "s#/opt/python/cp312-cp312/include/python3.12#$PYINC#g; s#[^ ;\"]*site-packages/numpy/_core/include#$NPINC#g" "$f"
done

# Build stork_msgs and the fixture when they changed since the last build.
STAMP="$BUILD/.msg-stamp"
FIXTURE=tests/ros/fixtures/tactile_msgs
HASH=$(cat msg/package.xml msg/CMakeLists.txt msg/msg/*.msg msg/srv/*.srv msg/action/*.action \
  $FIXTURE/package.xml $FIXTURE/CMakeLists.txt $FIXTURE/msg/*.msg | sha256sum | cut -d' ' -f1)
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$HASH" ] || [ ! -f "$BUILD/install/setup.bash" ]; then
  echo "building stork_msgs and the tactile_msgs fixture with colcon into $BUILD"
  mkdir -p "$BUILD"
  (
    cd "$BUILD"
    export PATH="$VENV/bin:$PATH"
    CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV" \
      colcon --log-base "$BUILD/log" build --base-paths "$ROOT/msg" "$ROOT/$FIXTURE" \
      --build-base "$BUILD/build" --install-base "$BUILD/install" \
      --cmake-args -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF >"$BUILD/colcon.log" 2>&1 \
      || { tail -40 "$BUILD/colcon.log" >&2; echo "error: colcon build of msg/ failed (log: $BUILD/colcon.log)" >&2; exit 1; }
  )
  echo "$HASH" > "$STAMP"
fi
echo "ROS 2 venv ready: $VENV; stork_msgs (and the tactile_msgs fixture) built in $BUILD/install"
echo "to use it: source $VENV/bin/activate; set +u; source $BUILD/install/setup.bash; set -u"
