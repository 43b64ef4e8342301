<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of the uav-wet nodes (uav_wet_ros.wire.topics.run_node points
  FASTDDS_DEFAULT_PROFILES_FILE here unless the user already set it).

  A running participant answers a newly started one only with its next periodic announcement
  (Fast DDS default period 3 s), so a node that joins a running system (an agent restarted
  mid-episode, or started after the others) waited 0 to 3 s for discovery: measured 0.6 s or
  3.4-3.6 s from process start to first command, at random. Announcing every 0.25 s: 0.6-0.8 s
  in 5 of 5 tries (0.5 s: 0.5-1.6 s), for a few hundred small loopback datagrams per second.

  A participant that stops announcing (a process killed with SIGKILL) leaves the graph after the
  lease duration: 3 s here (Fast DDS default 20 s), so that a node restarted after a crash is
  the publisher its readers take a topic from (uav_wet_ros.wire.trust) within 3 s.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="uav_wet_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>3</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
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
