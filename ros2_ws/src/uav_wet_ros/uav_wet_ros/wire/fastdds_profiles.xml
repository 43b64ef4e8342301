<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults of the uav-wet nodes (uav_wet_ros.wire.topics.run_node points
  FASTDDS_DEFAULT_PROFILES_FILE here unless the user already set it).

  Announcements every 1 s (Fast DDS default 3 s). A node that joins a running system (an agent
  restarted mid-episode, or started after the others) is often found at once, but sometimes
  only at the running participants' next announcement: with the default 3 s, a restarted
  agent's first command came 1.7-3.8 s after its process started (uav-wet bench cli-soak, 5
  rejoins: 1.68, 1.95, 2.64, 3.54, 3.79 s); every 1 s: 1.51-1.68 s (5 of 5), the same as every
  0.25 s (1.65-1.86 s, 4 of 4), with a quarter of the announcements (each takes the
  participant's discovery lock, which a discovery freeze of Fast DDS was seen holding;
  docs/performance.md, "Health, restarts and the CLI soak").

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
              <sec>1</sec>
              <nanosec>0</nanosec>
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
