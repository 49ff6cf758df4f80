<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>halfcar_gym</name>
  <version>0.1.0</version>
  <description>The half-car as a Gymnasium environment (halfcar/HalfCar-v0), its vector environment and a CMA-ES trainer of policy files (ROS-free).</description>
  <maintainer email="halfcar@example.org">halfcar maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>halfcar_plant</exec_depend>
  <exec_depend>halfcar_controller</exec_depend>
  <exec_depend>halfcar_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip (no rosdep key; pip install -r requirements.txt): gymnasium cma -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
