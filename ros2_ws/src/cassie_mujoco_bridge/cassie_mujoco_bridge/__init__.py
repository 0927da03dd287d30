"""MuJoCo simulation of Cassie at 2 kHz with the downstep terrain, bridged to ROS 2."""
