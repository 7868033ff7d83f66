# fish_twin on a sourced ROS 2 installation (default ROS 2 Jazzy, the LTS; Ubuntu 24.04).
#   docker build -f docker/Dockerfile -t fish_twin .
#   docker build -f docker/Dockerfile --build-arg ROS_DISTRO=kilted -t fish_twin:kilted .
#   docker run --rm -it fish_twin make demo
# rclpy and the message packages come from the image's ROS 2 (apt); `make` sees rclpy and
# skips the PyPI ROS 2 wheels, creating the virtualenv with the system site packages.
ARG ROS_DISTRO=jazzy
FROM ros:${ROS_DISTRO}-ros-base
ARG ROS_DISTRO

# The ROS packages follow the base image's own versions; pinning them would break on every sync.
# hadolint ignore=DL3008
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip make \
        ros-${ROS_DISTRO}-diagnostic-msgs ros-${ROS_DISTRO}-std-srvs ros-${ROS_DISTRO}-rmw-fastrtps-cpp \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /fish_twin
COPY . .
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV ROS_DISTRO=${ROS_DISTRO}
RUN . "/opt/ros/${ROS_DISTRO}/setup.bash" && make install
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/bin/bash", "-c", "source \"/opt/ros/${ROS_DISTRO}/setup.bash\" && exec \"$@\"", "--"]
CMD ["make", "demo"]
