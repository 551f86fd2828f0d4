"""The scenario runner: fly a world + plan through the real MAVLink stack and report on it.

``nsb-run`` starts the simulator (``python -m mavlink_sim``) and the companion (``python -m companion``) as
their own processes on free loopback ports and plays the ground station with MAVSDK through the
companion's ground-station endpoint, exactly as QGroundControl would. It never imports guidance or the
companion: it only talks to them over sockets and reads the files they write (truth track, tlog).

``nsb-plot`` draws the same figures from any flight log.
"""
