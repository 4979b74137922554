"""Robots as data: each bundled robot is a folder (``<name>/robot.yaml`` and its MJCF); see
:mod:`jumpcli.robots.description` for the robot file and :mod:`jumpcli.robots.params` for what is derived."""
