<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>halfcar_bringup</name>
  <version>0.1.0</version>
  <description>Launch, configuration, the run path (embedded graph), metrics, studies, figures and the halfcar CLI.</description>
  <maintainer email="halfcar@example.org">halfcar maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>road_profile</exec_depend>
  <exec_depend>halfcar_plant</exec_depend>
  <exec_depend>halfcar_controller</exec_depend>
  <exec_depend>halfcar_bags</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2bag</exec_depend>
  <exec_depend>rosbag2_storage_mcap</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>ros2run</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- pip (no rosdep key; pip install -r requirements.txt): rosbags mcap backports zstandard distributed
       zlib_ng foxglove tqdm argcomplete optuna -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
