<?xml version="1.0"?>
<package format="3">
  <name>stork</name>
  <version>0.1.0</version>
  <description>Online tactile object classification with spatio-temporal Gaussian process experts (STORK-GP / STORK-TC), as a ROS 2 node.</description>
  <maintainer email="stork@example.org">stork developers</maintainer>
  <license>MIT</license>

  <!-- The node speaks DDS itself (ros2-client); stork_msgs is built first so that rclpy and
       rclcpp clients in the same workspace have the interfaces. -->
  <depend>stork_msgs</depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
