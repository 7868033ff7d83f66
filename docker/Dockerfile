# fish_twin on a sourced ROS 2 installation (ROS 2 Kilted, Ubuntu 24.04).
#   docker build -f docker/Dockerfile -t fish_twin .
#   docker run --rm -it fish_twin make demo
# rclpy and the message packages come from the image's ROS 2 (apt); `make` sees rclpy and
# skips the PyPI ROS 2 wheels, creating the virtualenv with the system site packages.
FROM ros:kilted-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-venv python3-pip make \
        ros-kilted-diagnostic-msgs ros-kilted-std-srvs ros-kilted-rmw-fastrtps-cpp \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /fish_twin
COPY . .
SHELL ["/bin/bash", "-c"]
RUN source /opt/ros/kilted/setup.bash && make install
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/kilted/setup.bash && exec \"$@\"", "--"]
CMD ["make", "demo"]
