# The suite on the official ROS 2 Jazzy image: packages built with colcon, `exo run` on a bag.
#
#   docker build -f docker/Dockerfile -t exo-suite .
#   docker run --rm -v "$PWD/bags:/data" exo-suite /data/run.mcap --out /data/out.mcap --fast
#
# rclpy and the message packages come from the image (apt), not from PyPI: requirements.txt's
# ros-jazzy-* wheels are for the venv outside ROS and are left out here. numpy stays the
# image's (the generated message modules are built against it), pinned for pip by a constraint.
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-colcon-common-extensions python3-numpy python3-scipy \
        python3-yaml ros-jazzy-rmw-fastrtps-cpp ros-jazzy-diagnostic-msgs \
        ros-jazzy-visualization-msgs ros-jazzy-rosgraph-msgs ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /ws/src/exo
COPY requirements.txt ./
RUN python3 -c 'import numpy; print(f"numpy=={numpy.__version__}")' > /tmp/constraints.txt \
    && grep -v -E '^(ros-jazzy-|numpy==|scipy==|PyYAML==)' requirements.txt > /tmp/requirements-image.txt \
    && pip3 install -c /tmp/constraints.txt -r /tmp/requirements-image.txt

COPY . .
WORKDIR /ws
RUN source /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths src/exo/exo_msgs_py src/exo/ros2_pkgs \
        --packages-select exo_msgs_py exo_core exo_nodes

# Each graph its own domain, discovery kept on this host (override with -e at `docker run`).
ENV ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST RMW_IMPLEMENTATION=rmw_fastrtps_cpp
RUN printf '#!/bin/bash\nsource /opt/ros/jazzy/setup.bash\nsource /ws/install/setup.bash\nexec exo run "$@"\n' \
        > /usr/local/bin/exo-run && chmod +x /usr/local/bin/exo-run
ENTRYPOINT ["/usr/local/bin/exo-run"]
CMD ["--help"]
