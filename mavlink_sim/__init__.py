"""A vessel simulator that speaks MAVLink like the boat's flight controller, and the scenario runner."""
