<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>imdrive_sensorless</name>
  <version>0.1.0</version>
  <description>
    Sensorless control of induction-motor drives: plant/inverter simulator, robust descriptor
    Kalman filter (RDKF) with TLS EXIN speed adaptation (Alonge, D'Ippolito, Sferlazza,
    IEEE TIE 2014), PI cascade controller, MCAP recording and offline estimator comparison.
  </description>
  <maintainer email="imdrive@example.com">imdrive_sensorless developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>
  <exec_depend>launch_yaml</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the Python mcap library (bags): rosdistro has no key for it; its pip key
       mcap-ros2-support depends on mcap, so rosdep installs mcap through it (with pip) -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- without a rosdep key, optional, from pip extras: pyarrow (the sweep's Parquet store,
       extra parquet), distributed (the Dask backend, extra dask), foxglove-sdk (the live
       view, extra live); a command that needs one says which extra installs it -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-rosdep</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
