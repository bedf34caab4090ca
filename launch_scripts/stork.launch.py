"""ROS 2 launch file for the stork node: `ros2 launch launch_scripts/stork.launch.py
[config:=config/stork.yaml] [model_dir:=DIR] [namespace:=/NS]`.

The node is a plain executable (Rust, no ROS package install needed), started through
ExecuteProcess; ROS arguments are passed as the node understands them (`--ros-args -r __ns:=`).
DDS Security: a stork built with `--features security` and the usual variables in the
environment (ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce, ROS_SECURITY_KEYSTORE,
ROS_SECURITY_ENCLAVE_OVERRIDE=/stork), which the process inherits; docs/dds-security.md.

If the node dies it is started again after 2 s (`respawn`): every acknowledged label is on disk
before its answer, so a restart loses at most the grasp in progress (tests/ros/test_crash.py).
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.substitutions import LaunchConfiguration

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def generate_launch_description():
    stork = os.environ.get("STORK_BIN", os.path.join(ROOT, "target", "release", "stork"))
    args = [
        DeclareLaunchArgument("config", default_value=os.path.join(ROOT, "config", "stork.yaml")),
        DeclareLaunchArgument("model_dir", default_value=""),
        DeclareLaunchArgument("namespace", default_value="/"),
    ]
    cmd = [stork, "node", "--config", LaunchConfiguration("config"),
           "--ros-args", "-r", ["__ns:=", LaunchConfiguration("namespace")],
           "-p", ["node.model_dir:=", LaunchConfiguration("model_dir")]]
    return LaunchDescription(args + [
        ExecuteProcess(cmd=cmd, output="screen", name="stork",
                       additional_env={"ROS_DISTRO": "kilted"},
                       respawn=True, respawn_delay=2.0),
    ])
