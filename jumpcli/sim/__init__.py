"""Simulation: the one package of jumpcli that imports :mod:`mujoco`.

- :mod:`~jumpcli.sim.scene`: the scene, the robot's MJCF (a
  :class:`jumpcli.robots.description.RobotDescription`; default the bundled Mini Cheetah) with its
  position servos swapped for torque motors and a variant applied (mass, inertia, payload), plus
  the terrain;
- :mod:`~jumpcli.sim.ids`: the robot's named elements in a compiled model;
- :mod:`~jumpcli.sim.measure`: the robot as the planner and controllers see it
  (:func:`~jumpcli.sim.measure.robot_params`, measured once per robot and kept in the user cache,
  :mod:`jumpcli.cache`: a process that finds it there imports no MuJoCo);
- :mod:`~jumpcli.sim.mjcf`: an MJCF read as XML (includes expanded, asset paths absolute), no MuJoCo;
- :mod:`~jumpcli.sim.simulation`: :class:`~jumpcli.sim.simulation.Simulation`, what a tracking
  controller needs of MuJoCo: reset on the terrain, torque steps, a measured state, foot
  Jacobians, contact forces and inverse dynamics;
- :mod:`~jumpcli.sim.geometry`: the robot's geoms and body poses for drawing it.

Conventions: world frame z up, SI units, angles in radians. The body frame is the trunk's
(x forward, y left, z up). Per-foot arrays follow the robot file's leg order and (12,) joint
arrays its joints, leg-major (abduction, hip, knee per leg). Joint angles are the MJCF's own, with
its signs: the closed-form leg kinematics (:class:`jumpcli.robots.kinematics.LegGeometry`) reads
each joint's axis and the knee's range, so a knee about +y flexing negative (the Menagerie's) and
one about -y flexing positive (our Mini Cheetah's) are the same to every caller. A foot's *contact
point* is the bottom of its sphere, ``foot_radius_m`` below the sphere centre along world z: the
point touching horizontal ground, which is all the terrain here has (flat ground, box tops).
Forces are those the ground applies ON the robot.
"""
