"""ROS 2 launch file for the stork node: `ros2 launch stork stork.launch.py` from a colcon
workspace, or `ros2 launch launch_scripts/stork.launch.py` from the repository;
`[config:=CONFIG] [model_dir:=DIR] [namespace:=/NS] [lifecycle:=true]`.

With `lifecycle:=true` the node is a managed node (`node.lifecycle`): it starts unconfigured and a
lifecycle manager (or `ros2 lifecycle set`) configures and activates it.

The node is a plain executable (Rust), started through ExecuteProcess: `$STORK_BIN` if set, else
the workspace's installed `lib/stork/stork` when this file is installed (`share/stork/`), else
the repository's `target/release/stork`. The default configuration is the `config/stork.yaml`
beside it (installed in `share/stork/config/`). ROS arguments are passed as the node
understands them (`--ros-args -r __ns:=`).
DDS Security: a stork built with `--features security` and the usual variables in the
environment (ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce, ROS_SECURITY_KEYSTORE,
ROS_SECURITY_ENCLAVE_OVERRIDE=/stork), which the process inherits; docs/dds-security.md.

If the node dies it is started again after 2 s (`respawn`): every acknowledged label is on disk
before its answer, so a restart loses at most the grasp in progress (tests/ros/test_crash.py).
"""
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def executable():
    """The stork binary: $STORK_BIN, the install space's, or the repository's release build."""
    if os.environ.get("STORK_BIN"):
        return os.environ["STORK_BIN"]
    # Installed, this file is <prefix>/share/stork/launch_scripts/stork.launch.py.
    prefix = os.path.dirname(os.path.dirname(ROOT))
    installed = os.path.join(prefix, "lib", "stork", "stork")
    if os.path.basename(os.path.dirname(ROOT)) == "share" and os.access(installed, os.X_OK):
        return installed
    return os.path.join(ROOT, "target", "release", "stork")


def generate_launch_description():
    # Imported here, so that `executable` can be checked where `launch` is not installed.
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, ExecuteProcess
    from launch.substitutions import LaunchConfiguration

    stork = executable()
    args = [
        DeclareLaunchArgument("config", default_value=os.path.join(ROOT, "config", "stork.yaml")),
        DeclareLaunchArgument("model_dir", default_value=""),
        DeclareLaunchArgument("namespace", default_value="/"),
        DeclareLaunchArgument("lifecycle", default_value="false"),
    ]
    cmd = [stork, "node", "--config", LaunchConfiguration("config"),
           "--ros-args", "-r", ["__ns:=", LaunchConfiguration("namespace")],
           "-p", ["node.model_dir:=", LaunchConfiguration("model_dir")],
           "-p", ["node.lifecycle:=", LaunchConfiguration("lifecycle")]]
    return LaunchDescription(args + [
        ExecuteProcess(cmd=cmd, output="screen", name="stork",
                       additional_env={"ROS_DISTRO": "kilted"},
                       respawn=True, respawn_delay=2.0),
    ])
