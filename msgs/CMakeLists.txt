# The zsel_msgs ROS 2 interface package: build it with colcon next to a ROS 2 install to get
# C++/Python bindings of the messages the zsel nodes publish (the Rust crate in this folder is
# the same interfaces as serde types; colcon ignores it).
cmake_minimum_required(VERSION 3.8)
project(zsel_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AudioClip.msg"
  "msg/EpisodeInfo.msg"
  "msg/EpisodeResult.msg"
  "msg/NavAction.msg"
  "msg/NavStatus.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
