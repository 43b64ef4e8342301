# uav-wet on the official ROS 2 image: every node of the system (world_sim, uav_agent,
# central_controller) from one image; docker/compose.yaml runs each in its own container.
# Build from the repository root:  docker build -f docker/Dockerfile -t uav-wet .
# (Not built on the development machines, which have no Docker engine.)
FROM ros:kilted-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

# The core's dependencies, pinned as in requirements.txt; torch from the CPU wheel index.
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip \
    && rm -rf /var/lib/apt/lists/*
RUN pip3 install numpy==2.4.6 PyYAML==6.0.4 safetensors==0.8.0 \
    && pip3 install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

# The project (docker/Dockerfile.dockerignore keeps the venv and build outputs out).
COPY . /uav-wet
WORKDIR /uav-wet/ros2_ws
RUN source /opt/ros/${ROS_DISTRO}/setup.bash \
    && colcon build --event-handlers console_direct- \
    && rm -rf build log

# Containers reach each other over the compose network: discovery on the subnet, and UDP only
# (Fast DDS would otherwise try shared memory, which separate containers do not share).
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET FASTDDS_BUILTIN_TRANSPORTS=UDPv4
WORKDIR /uav-wet
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "uav_wet_ros", "world_sim", "--ros-args", \
     "--params-file", "/uav-wet/params/paper_test.yaml"]
