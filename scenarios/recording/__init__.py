"""Recording runs to MCAP (ROS 2 profile): the writer, the recorder node, recovery, reading."""
