#!/usr/bin/env bash
# Builds the repository as a ROS 2 user would: a fresh copy in a colcon workspace's src/,
# `colcon build` of stork_msgs (ament_cmake) and stork (ament_cargo, through colcon-ros-cargo
# and cargo-ament-build, both installed here if missing); then checks the install space with
# ament_index_python and runs rclpy tests of tests/ros against the installed node.
# Needs the ROS venv of launch_scripts/setup_ros_env.sh. STORK_COLCON_WS sets the workspace
# (default target/colcon-ws; it is rebuilt from scratch).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
VENV=${STORK_ROS_VENV:-$ROOT/.venv-ros}
WS=${STORK_COLCON_WS:-$ROOT/target/colcon-ws}
PY="$VENV/bin/python"
[ -x "$PY" ] || { echo "error: run bash launch_scripts/setup_ros_env.sh first" >&2; exit 1; }

if ! "$PY" -c 'import colcon_ros_cargo, colcon_cargo' >/dev/null 2>&1; then
  "$PY" -m pip install --quiet --disable-pip-version-check colcon-ros-cargo==0.2.0 colcon-cargo==0.2.0
fi
if ! cargo ament-build --help >/dev/null 2>&1; then
  cargo install --locked cargo-ament-build --version 0.1.11
fi

# A fresh copy of the repository: the committed tree, as a clone has it.
rm -rf "$WS"
mkdir -p "$WS/src/stork"
git archive --format=tar HEAD | tar -xf - -C "$WS/src/stork"

echo "colcon build in $WS (stork_msgs, then stork)"
(
  cd "$WS"
  export PATH="$VENV/bin:$PATH"
  # The three lines of the README, less the clone: the interfaces' CMake arguments only make
  # the wheels' CMake find this venv's Python.
  CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV" \
    colcon build --paths src/stork src/stork/msg --cargo-args --features cli \
    --cmake-args -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF >"$WS/colcon.log" 2>&1 \
    || { tail -60 "$WS/colcon.log" >&2; echo "error: colcon build failed (log: $WS/colcon.log)" >&2; exit 1; }
)

# The install space, as `ros2 run` and `ros2 launch` find things in it.
(
  set +u
  source "$VENV/bin/activate"
  source "$WS/install/setup.bash"
  set -u
  python - <<'PY'
import os
from ament_index_python.packages import get_package_prefix, get_package_share_directory

prefix = get_package_prefix("stork")
share = get_package_share_directory("stork")
exe = os.path.join(prefix, "lib", "stork", "stork")
assert os.access(exe, os.X_OK), f"{exe} is not an executable"
for rel in ["package.xml", "launch_scripts/stork.launch.py", "config/stork.yaml", "foxglove/stork.json"]:
    assert os.path.isfile(os.path.join(share, rel)), f"share/stork/{rel} is missing"
msgs = get_package_share_directory("stork_msgs")
assert os.path.isfile(os.path.join(msgs, "msg", "TactileState.msg")), msgs
import stork_msgs.msg  # noqa: F401  (the workspace's interfaces import)
# The installed launch file starts the installed executable with the installed configuration.
import importlib.util
spec = importlib.util.spec_from_file_location("launch_file", os.path.join(share, "launch_scripts/stork.launch.py"))
launch_file = importlib.util.module_from_spec(spec)
spec.loader.exec_module(launch_file)
os.environ.pop("STORK_BIN", None)
assert launch_file.executable() == exe, (launch_file.executable(), exe)
assert launch_file.ROOT == share, (launch_file.ROOT, share)
print(f"install space: {prefix} (executable, launch file, configuration, Foxglove layout, stork_msgs)")
PY
)
"$WS/install/stork/lib/stork/stork" --version

# The rclpy tests against the installed node.
STORK_BIN="$WS/install/stork/lib/stork/stork" bash tests/ros/run.sh \
  -k "grasps_posteriors_decisions_labels or forget_save_and_restart or never_taught" "$@"
