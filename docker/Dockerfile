# uav-wet on the official ROS 2 image: every node of the system (world_sim, uav_agent,
# central_controller) from one image; docker/compose.yaml runs each in its own container.
# Build from the repository root, for ROS 2 Kilted (the default) or Jazzy (LTS):
#   docker build -f docker/Dockerfile -t uav-wet .
#   docker build -f docker/Dockerfile --build-arg ROS_DISTRO=jazzy -t uav-wet:jazzy .
# (Not built on the development machines, which have no Docker engine.)
ARG ROS_DISTRO=kilted
FROM ros:${ROS_DISTRO}-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

# What rosdep resolves from the packages' package.xml (rclpy, the messages, python3-numpy,
# python3-yaml, python3-matplotlib, python3-tqdm) from the distribution's apt repository ...
COPY ros2_ws/src /uav-wet/ros2_ws/src
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3-pip \
    && rosdep update --rosdistro "${ROS_DISTRO}" \
    && rosdep install --from-paths /uav-wet/ros2_ws/src --ignore-src -y --rosdistro "${ROS_DISTRO}" \
    && rm -rf /var/lib/apt/lists/*
# ... and what rosdep cannot provide, by pip, pinned as in requirements.txt (torch from the CPU
# wheel index): the policy weights' format, the learner, the PettingZoo adapter.
RUN pip3 install safetensors==0.8.0 gymnasium==1.4.0 pettingzoo==1.27.0 \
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
