<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dvgt2_ros</name>
  <version>0.1.0</version>
  <description>
    DVGT-2 (Vision-Geometry-Action model) for ROS 2 Jazzy: a streaming node that turns
    synchronised multi-camera images into per-pixel geometry, ego motion and an 8-step future
    trajectory, plus rosbags-based dataset converters, a bag player, an offline runner,
    evaluation metrics and benchmarks.
  </description>
  <maintainer email="maintainers@dvgt2-ros.org">dvgt2_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <url type="repository">https://github.com/dvgt2-ros/dvgt2_ros</url>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pytorch-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- optional: TF broadcasting is enabled only where tf2_ros is importable -->
  <exec_depend>tf2_ros</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
