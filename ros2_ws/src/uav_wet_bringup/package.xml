<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_wet_bringup</name>
  <version>0.1.0</version>
  <description>Launch files of uav-wet: the world simulator, one agent process per UAV and the central controller.</description>
  <maintainer email="dev@uav-wet.invalid">uav-wet developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>uav_wet_ros</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
