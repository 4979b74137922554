"""Control: the takeoff controllers (VBOC, open loop, plugins) and the run-up gait."""
