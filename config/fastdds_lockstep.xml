<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for the lockstep across processes (opt in):
    FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix gyro_loop)/share/gyro_loop/config/fastdds_lockstep.xml
  A reliable writer sends a heartbeat with every sample by default, and each reader answers it
  with an ACKNACK: two more shared-memory messages (and thread wake-ups) per loop message. Here
  heartbeats go out every 100 ms instead; a lost sample (rare on shared memory) is repaired
  within ~100 ms, and the end-of-run acknowledgement waits at most as long. Everything the ROS
  QoS sets (reliability, durability, history, depth) still comes from the nodes.
  Measured: bench/loop.py, configurations "three" and "three, profile".
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="gyro_loop_writer" is_default_profile="true">
      <qos>
        <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
      </qos>
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
