<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 policy of the uav-wet graph: uav_wet_ros/system/sros2.py wrote it. -->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/uav_wet/world">
      <profiles>
        <profile ns="/" node="world_sim">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/iot/hoe</topic>
            <topic>/iot/battery</topic>
            <topic>/iot/positions</topic>
            <topic>/global/observation</topic>
            <topic>/global/action</topic>
            <topic>/global/reward</topic>
            <topic>/world/params_digest</topic>
            <topic>/world/params</topic>
            <topic>/clock</topic>
            <topic>/markers</topic>
            <topic>/uav0/team_state</topic>
            <topic>/uav0/device_positions</topic>
            <topic>/uav0/observation</topic>
            <topic>/uav0/pose</topic>
            <topic>/uav0/battery</topic>
            <topic>/uav1/team_state</topic>
            <topic>/uav1/device_positions</topic>
            <topic>/uav1/observation</topic>
            <topic>/uav1/pose</topic>
            <topic>/uav1/battery</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/uav0/command</topic>
            <topic>/uav1/command</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/uav_wet/uav0">
      <profiles>
        <profile ns="/uav0" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/uav0/command</topic>
            <topic>/uav0/policy_version</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/uav0/device_positions</topic>
            <topic>/uav0/team_state</topic>
            <topic>/uav0/observation</topic>
            <topic>/training/actor</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/uav_wet/uav1">
      <profiles>
        <profile ns="/uav1" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/uav1/command</topic>
            <topic>/uav1/policy_version</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/uav1/device_positions</topic>
            <topic>/uav1/team_state</topic>
            <topic>/uav1/observation</topic>
            <topic>/training/actor</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/uav_wet/controller">
      <profiles>
        <profile ns="/" node="central_controller">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/training/actor</topic>
            <topic>/training/version</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/global/observation</topic>
            <topic>/global/action</topic>
            <topic>/global/reward</topic>
            <topic>/iot/positions</topic>
            <topic>/world/params_digest</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
