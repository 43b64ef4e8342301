<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_wet</name>
  <version>0.1.0</version>
  <description>Core of uav-wet: the multi-UAV wireless-energy-transfer model, batched simulator, MAGRL learning and baselines. Never imports rclpy.</description>
  <maintainer email="dev@uav-wet.invalid">uav-wet developers</maintainer>
  <license>Apache-2.0</license>
  <!-- rosdep keys; safetensors, torch, gymnasium and pettingzoo have none: pip (README) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
