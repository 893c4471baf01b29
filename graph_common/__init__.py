"""What every node and tool of the graph shares, and no one of them owns: the contract's names and
codes (:mod:`.conventions`), the nodes' rclpy glue (:mod:`.ros_common`), typed values
(:mod:`.schema`), the kernel cache (:mod:`.compiling`), a run's child processes
(:mod:`.process`), the file formats (:mod:`.formats`) and the ROS interface packages built at
set-up (:mod:`.interfaces`). It imports none of the nodes' packages."""
