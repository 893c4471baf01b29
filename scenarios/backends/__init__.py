"""The three ways a run is carried out (composed, processes, inprocess) and what drives them:
the orchestrator, the compiled closed loop, the kernel warm-up, ROS domain leases."""
