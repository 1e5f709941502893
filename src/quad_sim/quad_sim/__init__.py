"""High-fidelity quadrotor simulator (thesis §4.1) as a pure core and a ROS 2 node."""
