"""The companion-computer service: MAVLink links and routing, mission sync, the control loop."""
