# The IdsList message of hri_msgs only (see ../README.md); built by scripts/setup.sh when hri_msgs is missing.
cmake_minimum_required(VERSION 3.8)
project(hri_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/IdsList.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
