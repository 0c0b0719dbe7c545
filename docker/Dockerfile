# robovac on a real ROS 2 Jazzy install: colcon build, then `ros2 run`, `ros2 bag` and
# `ros2 topic echo` work as on any ROS robot.
#   docker build -f docker/Dockerfile -t robovac .
#   docker run --rm -it robovac ros2 run robovac_bringup bringup --out /tmp/run
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-numba python3-yaml python3-shapely python3-pil \
        ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*
# Not packaged for Debian/Ubuntu: from PyPI, pinned as in requirements.txt.
RUN pip3 install --break-system-packages pybullet==3.2.7 filterpy==2.0.0 rosbags==0.11.9

WORKDIR /ws
COPY src/ src/
RUN . /opt/ros/jazzy/setup.sh && colcon build --base-paths src

RUN echo '. /opt/ros/jazzy/setup.bash && . /ws/install/setup.bash' >> /root/.bashrc
ENTRYPOINT ["/bin/bash", "-c", ". /opt/ros/jazzy/setup.bash && . /ws/install/setup.bash && exec \"$@\"", "--"]
CMD ["ros2", "run", "robovac_bringup", "bringup", "--out", "/tmp/run"]
