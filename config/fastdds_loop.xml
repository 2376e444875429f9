<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile the imdrive_sensorless nodes load when no profile file is set
  (nodes/spin.py, use_loop_profile): a reliable writer sends a heartbeat every 50 ms
  instead of every 3 s, so a sample lost in the transport (a queue that overflowed under a
  burst of messages) is repaired within tens of milliseconds, well inside the plant's 1 s
  command timeout. Merge this data_writer element into your own file if you set
  FASTRTPS_DEFAULT_PROFILES_FILE yourself.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="imdrive_sensorless_loop_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
