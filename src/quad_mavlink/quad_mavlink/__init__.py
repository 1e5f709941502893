"""quad_mavlink: MAVLink bridge to a real vehicle, and the simulator as a MAVLink vehicle.

Pure cores (no rclpy): :mod:`.mav` (pymavlink v2 'common' import), :mod:`.link` (transports,
endpoint, counters, signing), :mod:`.timesync`, :mod:`.autopilot` (capabilities and mode tables),
:mod:`.convert` (MAVLink fields <-> NED/FRD core quantities), :mod:`.bridge_core`,
:mod:`.vehicle_core` and :mod:`.sim_vehicle` (the ROS-free simulated vehicle process).
ROS nodes: :mod:`.bridge_node` (``mavlink_bridge``), :mod:`.responder_node` (test/bench helper).
"""
