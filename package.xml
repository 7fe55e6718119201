<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hev_ecms_ros</name>
  <version>0.1.0</version>
  <description>Onboard driving-cycle prediction (3-D Markov chain) and predictive ECMS energy management for parallel hybrid electric vehicles.</description>
  <maintainer email="dev@hev-ecms-ros.invalid">hev_ecms_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every third-party module the package imports has its rosdep key here
       (test/test_package_xml.py checks it against an import scan). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip key (rosdistro rosdep/python.yaml); installs mcap as its dependency -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- hev-ecms sweep: the progress bar (Dask's distributed has no rosdep key: pip) -->
  <exec_depend>python3-tqdm</exec_depend>
  <!-- hev-ecms import: GPX and NMEA readers, WGS-84 geodesics (fitdecode has no rosdep key:
       pip, requirements.txt) -->
  <exec_depend>python3-gpxpy</exec_depend>
  <exec_depend>python3-pynmea2</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <!-- launch/hev_graph.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- pip key: the independent bag reader the tests compare with -->
  <test_depend>python3-rosbags-pip</test_depend>
  <!-- the Foxglove bridge test's WebSocket client. The bridge itself imports the PyPI
       foxglove-sdk, which has no rosdep key (pip, requirements.txt) -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
