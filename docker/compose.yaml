# The uav-wet system with one container per node: the world, the central controller and one
# agent per UAV (the test scenario's two). From the repository root:
#   docker compose -f docker/compose.yaml up --build --abort-on-container-exit
# The world runs one episode and exits (--abort-on-container-exit then stops the rest); the
# episode (OUT.npz layout of `uav-wet replay`) and the controller's experience file land in
# runs/docker/. POLICY and PARAMS choose another actor or scenario, e.g.
#   POLICY=/uav-wet/policies/paper_test PARAMS=/uav-wet/params/paper_test.yaml docker compose ...
# For more UAVs add services uav2, uav3, ... with __ns:=/uav2, ... (paper_train.yaml has 4).
# Not run on the development machines (no Docker engine there).
name: uav-wet

x-node: &node
  image: uav-wet:${UAV_WET_ROS_DISTRO:-kilted}
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      ROS_DISTRO: ${UAV_WET_ROS_DISTRO:-kilted}  # or jazzy: UAV_WET_ROS_DISTRO=jazzy docker compose ...
  environment:
    # Not domain 0 (where any ROS 2 process on the network looks first); ROS_DOMAIN_ID=N
    # docker compose ... chooses another.
    ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-73}"
  networks: [uav-wet]
  volumes:
    - ../runs:/uav-wet/runs
  init: true  # forwards SIGINT/SIGTERM to the node, which then exits cleanly

services:
  world:
    <<: *node
    command: >-
      ros2 run uav_wet_ros world_sim --ros-args
      --params-file ${PARAMS:-/uav-wet/params/paper_test.yaml}
      -p seed:=${SEED:-0} -p wait_for_controller:=true -p exit_after_episode:=true
      -p record_path:=/uav-wet/runs/docker/episode.npz

  controller:
    <<: *node
    command: >-
      ros2 run uav_wet_ros central_controller --ros-args
      --params-file ${PARAMS:-/uav-wet/params/paper_test.yaml}
      -p experience_path:=/uav-wet/runs/docker/experience.uwx

  uav0:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/uav0
      --params-file ${PARAMS:-/uav-wet/params/paper_test.yaml}
      -p policy:=${POLICY:-/uav-wet/policies/paper_test} -p seed:=${SEED:-0}

  uav1:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/uav1
      --params-file ${PARAMS:-/uav-wet/params/paper_test.yaml}
      -p policy:=${POLICY:-/uav-wet/policies/paper_test} -p seed:=${SEED:-0}

networks:
  uav-wet:  # the nodes' own network: DDS discovery reaches these containers only
    internal: true  # and no route out of it
