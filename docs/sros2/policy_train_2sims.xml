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
            <service>/sim0/world_sim/change_state</service>
            <service>/sim0/uav0/uav_agent/change_state</service>
            <service>/sim0/uav1/uav_agent/change_state</service>
            <service>/sim1/world_sim/change_state</service>
            <service>/sim1/uav0/uav_agent/change_state</service>
            <service>/sim1/uav1/uav_agent/change_state</service>
            <service>/central_controller/change_state</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/uav_wet/world0">
      <profiles>
        <profile ns="/sim0" node="world_sim">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim0/iot/hoe</topic>
            <topic>/sim0/iot/battery</topic>
            <topic>/sim0/iot/positions</topic>
            <topic>/sim0/global/observation</topic>
            <topic>/sim0/global/action</topic>
            <topic>/sim0/global/reward</topic>
            <topic>/sim0/world/params_digest</topic>
            <topic>/sim0/world/params</topic>
            <topic>/clock</topic>
            <topic>/sim0/markers</topic>
            <topic>/sim0/uav0/team_state</topic>
            <topic>/sim0/uav0/device_positions</topic>
            <topic>/sim0/uav0/observation</topic>
            <topic>/sim0/uav0/pose</topic>
            <topic>/sim0/uav0/battery</topic>
            <topic>/sim0/uav1/team_state</topic>
            <topic>/sim0/uav1/device_positions</topic>
            <topic>/sim0/uav1/observation</topic>
            <topic>/sim0/uav1/pose</topic>
            <topic>/sim0/uav1/battery</topic>
            <topic>/diagnostics</topic>
            <topic>/sim0/world_sim/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim0/uav0/command</topic>
            <topic>/sim0/uav1/command</topic>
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
    <enclave path="/uav_wet/sim0_uav0">
      <profiles>
        <profile ns="/sim0/uav0" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim0/uav0/command</topic>
            <topic>/sim0/uav0/policy_version</topic>
            <topic>/diagnostics</topic>
            <topic>/sim0/uav0/uav_agent/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim0/uav0/device_positions</topic>
            <topic>/sim0/uav0/team_state</topic>
            <topic>/sim0/uav0/observation</topic>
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
    <enclave path="/uav_wet/sim0_uav1">
      <profiles>
        <profile ns="/sim0/uav1" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim0/uav1/command</topic>
            <topic>/sim0/uav1/policy_version</topic>
            <topic>/diagnostics</topic>
            <topic>/sim0/uav1/uav_agent/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim0/uav1/device_positions</topic>
            <topic>/sim0/uav1/team_state</topic>
            <topic>/sim0/uav1/observation</topic>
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
    <enclave path="/uav_wet/world1">
      <profiles>
        <profile ns="/sim1" node="world_sim">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim1/iot/hoe</topic>
            <topic>/sim1/iot/battery</topic>
            <topic>/sim1/iot/positions</topic>
            <topic>/sim1/global/observation</topic>
            <topic>/sim1/global/action</topic>
            <topic>/sim1/global/reward</topic>
            <topic>/sim1/world/params_digest</topic>
            <topic>/sim1/world/params</topic>
            <topic>/clock</topic>
            <topic>/sim1/markers</topic>
            <topic>/sim1/uav0/team_state</topic>
            <topic>/sim1/uav0/device_positions</topic>
            <topic>/sim1/uav0/observation</topic>
            <topic>/sim1/uav0/pose</topic>
            <topic>/sim1/uav0/battery</topic>
            <topic>/sim1/uav1/team_state</topic>
            <topic>/sim1/uav1/device_positions</topic>
            <topic>/sim1/uav1/observation</topic>
            <topic>/sim1/uav1/pose</topic>
            <topic>/sim1/uav1/battery</topic>
            <topic>/diagnostics</topic>
            <topic>/sim1/world_sim/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim1/uav0/command</topic>
            <topic>/sim1/uav1/command</topic>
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
    <enclave path="/uav_wet/sim1_uav0">
      <profiles>
        <profile ns="/sim1/uav0" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim1/uav0/command</topic>
            <topic>/sim1/uav0/policy_version</topic>
            <topic>/diagnostics</topic>
            <topic>/sim1/uav0/uav_agent/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim1/uav0/device_positions</topic>
            <topic>/sim1/uav0/team_state</topic>
            <topic>/sim1/uav0/observation</topic>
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
    <enclave path="/uav_wet/sim1_uav1">
      <profiles>
        <profile ns="/sim1/uav1" node="uav_agent">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
            <topic>/sim1/uav1/command</topic>
            <topic>/sim1/uav1/policy_version</topic>
            <topic>/diagnostics</topic>
            <topic>/sim1/uav1/uav_agent/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/parameter_events</topic>
            <topic>/clock</topic>
            <topic>/sim1/uav1/device_positions</topic>
            <topic>/sim1/uav1/team_state</topic>
            <topic>/sim1/uav1/observation</topic>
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
            <topic>/sim0/global/observation</topic>
            <topic>/sim0/global/action</topic>
            <topic>/sim0/global/reward</topic>
            <topic>/sim0/iot/positions</topic>
            <topic>/sim0/world/params_digest</topic>
            <topic>/sim1/global/observation</topic>
            <topic>/sim1/global/action</topic>
            <topic>/sim1/global/reward</topic>
            <topic>/sim1/iot/positions</topic>
            <topic>/sim1/world/params_digest</topic>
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
