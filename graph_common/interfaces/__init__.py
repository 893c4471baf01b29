"""ROS interface packages the wheels lack, kept as their sources (``tf2_msgs/``: ROS 2 Jazzy's,
as geometry2 ships it, with its license; ``puma_ppc_msgs/``: the graph's own messages) and
built into the environment at set-up (:mod:`graph_common.interfaces.build`)."""
