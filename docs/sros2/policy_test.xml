<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 policy of the uav-wet graph: uav_wet_ros/system/sros2.py wrote it. -->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/uav_wet/manager">
      <profiles>
        <profile ns="/" node="system_manager">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/diagnostics</topic>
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
          <services request="ALLOW">
            <service>/world_sim/change_state</service>
            <service>/uav0/uav_agent/change_state</service>
            <service>/uav1/uav_agent/change_state</service>
            <service>/central_controller/change_state</service>
          </services>
        </profile>
      </profiles>
    </enclave>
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
            <topic>/diagnostics</topic>
            <topic>/world_sim/transition_event</topic>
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
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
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
            <topic>/diagnostics</topic>
            <topic>/uav0/uav_agent/transition_event</topic>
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
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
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
            <topic>/diagnostics</topic>
            <topic>/uav1/uav_agent/transition_event</topic>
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
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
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
            <topic>/diagnostics</topic>
            <topic>/central_controller/transition_event</topic>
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
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
