# Distributed MAGRL training with one container per node: two simulators (/sim0, /sim1), two
# exploring UAV agents in each, and the training central controller. From the repository root:
#   docker compose -f docker/compose.train.yaml up --build --abort-on-container-exit
# The controller stops when the run has its episodes (train.episodes); run folder runs/docker-train/
# (checkpoint.pt, progress.csv, policy/, best/, experience.uwx). A container restarted with the
# same command continues the run from its checkpoint. The settings below are the recipe
# mlp_shaped (recipes/mlp_shaped.yaml) with 4000 episodes. The worlds run the parameter file as it
# is: the controller derives its re-weighted training reward (train.train_xi2) from each slot
# itself, and refuses experience from a world whose parameter digest differs from its file's.
# Same processes as
#   uav-wet up --train --sims 2 --recipe mlp_shaped --params params/paper_test.yaml --train-param episodes:=4000
# Not run on the development machines (no Docker engine there).
name: uav-wet-train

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
  init: true

services:
  controller:
    <<: *node
    command: >-
      ros2 run uav_wet_ros central_controller --ros-args
      --params-file /uav-wet/params/paper_test.yaml -p mode:=train
      -p "sims:=['/sim0', '/sim1']" -p out:=/uav-wet/runs/docker-train
      -p train.params:=/uav-wet/params/paper_test.yaml -p train.width:=128 -p train.depth:=3
      -p train.speed_map:=cartesian -p train.shaping_k:=5.0 -p train.shaping_gamma:=1.0
      -p train.shaping_charge:=1.0 -p train.train_xi2:=1.0e-06 -p train.tau:=0.995
      -p train.gamma:=0.9 -p train.lr:=0.001 -p train.actor_lr:=0.001 -p train.episodes:=4000

  world0:
    <<: *node
    command: >-
      ros2 run uav_wet_ros world_sim --ros-args -r __ns:=/sim0 --params-file /uav-wet/params/paper_test.yaml
      -p seed:=10000000 -p mode:=lockstep -p wait_for_controller:=true
      -p markers:=false

  world1:
    <<: *node
    command: >-
      ros2 run uav_wet_ros world_sim --ros-args -r __ns:=/sim1 --params-file /uav-wet/params/paper_test.yaml
      -p seed:=20000000 -p mode:=lockstep -p wait_for_controller:=true
      -p markers:=false

  sim0_uav0:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/sim0/uav0 --params-file /uav-wet/params/paper_test.yaml
      -p mode:=train -p policy:=controller -p seed:=0

  sim0_uav1:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/sim0/uav1 --params-file /uav-wet/params/paper_test.yaml
      -p mode:=train -p policy:=controller -p seed:=0

  sim1_uav0:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/sim1/uav0 --params-file /uav-wet/params/paper_test.yaml
      -p mode:=train -p policy:=controller -p seed:=1

  sim1_uav1:
    <<: *node
    command: >-
      ros2 run uav_wet_ros uav_agent --ros-args -r __ns:=/sim1/uav1 --params-file /uav-wet/params/paper_test.yaml
      -p mode:=train -p policy:=controller -p seed:=1

networks:
  uav-wet:  # the nodes' own network: DDS discovery reaches these containers only
    internal: true  # and no route out of it
