cmake_minimum_required(VERSION 3.8)
project(stork_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TactileState.msg"
  "msg/GraspEvent.msg"
  "msg/ClassPosterior.msg"
  "msg/GraspDecision.msg"
  "msg/LabelRequest.msg"
  "msg/FleetRecord.msg"
  "msg/FleetSummary.msg"
  "srv/LabelFeedback.srv"
  "srv/ListClasses.srv"
  "srv/ForgetClass.srv"
  "srv/SaveModels.srv"
  "action/ClassifyGrasp.action"
  DEPENDENCIES std_msgs sensor_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
