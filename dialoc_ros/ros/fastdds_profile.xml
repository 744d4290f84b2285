<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The localizer node's Fast DDS profile (the node uses it unless FASTRTPS_DEFAULT_PROFILES_FILE,
  FASTDDS_DEFAULT_PROFILES_FILE or FASTDDS_BUILTIN_TRANSPORTS is set, or the RMW is not Fast DDS).

  Why: one turn's outputs on a map_server map are megabytes (the 32FC1 heatmap and the rgb8
  overlay at the map's resolution). Fast DDS's built-in shared-memory segment is 512 KB, so
  those go over UDP loopback in 64 KB fragments; with the kernel's default socket buffers some
  are dropped, and a reliable writer resends them only at its next heartbeat (3 s by default).
  A subscriber then gets a turn's outputs seconds late, the small ones too.

  What: a shared-memory segment large enough for a 1536 x 1504 map's outputs several times over
  (in a container, give /dev/shm at least 256 MB: docker's shm-size option), UDPv4 for other
  hosts and for discovery, and a 100 ms heartbeat so that a lost fragment is resent at once.
  ROS QoS (reliability, durability, depth) still come from the node (RMW_FASTRTPS_USE_QOS_FROM_XML
  is not set).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dialoc_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>dialoc_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dialoc_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dialoc_shm</transport_id>
        <transport_id>dialoc_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="dialoc_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
