"""Control: the takeoff force controllers (VBOC, open loop, VBOC replanning during takeoff, plugins), the phase controllers of a rollout
(settle, takeoff, flight, landing: :mod:`jumpcli.control.phase`) and the run-up gait."""
