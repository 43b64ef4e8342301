<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the uav-wet nodes when discovery is to stay on this host
  (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, the default of uav-wet up and of every node of this
  package): uav_wet_ros.wire.topics.run_node uses it, with the range SYSTEM_DEFAULT so that the rmw
  keeps these transports, unless the user set FASTDDS_DEFAULT_PROFILES_FILE.

  rmw_fastrtps's own LOCALHOST mode adds a UDPv4 transport without an interface allow-list, so
  each process still had UDP sockets on 0.0.0.0 and on the machine's address (measured with
  ss -tulpn). Here: shared memory, and UDPv4 on 127.0.0.1 only; discovery by unicast to
  127.0.0.1 (the participants of this host, as LOCALHOST does), no multicast. Nodes in LOCALHOST
  mode (a ros2 CLI, rclpy scripts) discover these nodes and are discovered by them.

  Discovery timing as in fastdds_profiles.xml: announcements every 1 s (a node joining a
  running system is found at once, not at the next announcement of Fast DDS's 3 s), lease 3 s (a SIGKILLed process leaves the
  graph within 3 s: uav_wet_ros.wire.trust re-pins to its restarted successor then).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>uav_wet_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>uav_wet_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="uav_wet_loopback_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>uav_wet_shm</transport_id>
          <transport_id>uav_wet_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>3</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>1</sec>
              <nanosec>0</nanosec>
            </leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
    <!-- Readers free a sample's buffer once it is taken (DYNAMIC): with rmw_fastrtps's
         PREALLOCATED_WITH_REALLOC each history buffer stays at the largest sample received, so
         a forged 50 MB array kept 50 MB per buffer after it was refused (docs/performance.md,
         "Floods"). Writers as rmw_fastrtps sets them. Read because the nodes run with
         RMW_FASTRTPS_USE_QOS_FROM_XML=1 (wire/dds.py), which hands rmw's history memory policy
         and publication mode to this file; every other QoS is still the nodes' own. -->
    <data_reader profile_name="uav_wet_reader" is_default_profile="true">
      <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    </data_reader>
    <data_writer profile_name="uav_wet_writer" is_default_profile="true">
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
      <qos>
        <publishMode>
          <kind>SYNCHRONOUS</kind>
        </publishMode>
      </qos>
    </data_writer>
  </profiles>
</dds>
