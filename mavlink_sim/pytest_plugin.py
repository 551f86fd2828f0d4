"""pytest plugin (entry point ``nsb_sim``): fixtures that start the simulator; filled in by the simulator."""
