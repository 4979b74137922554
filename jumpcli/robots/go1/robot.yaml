# A robot for jumpcli: what its MJCF cannot tell. Everything else (masses, inertias, hip
# positions, link lengths, reach, joint and torque limits, stand height, gains, force bounds)
# is derived from the compiled model.

# Name shown in tables and recorded in plan and rollout files; `robot: go1` and `--robot go1`
# choose this bundled robot.
name: go1
description: Unitree Go1-class (our MJCF from the MuJoCo Menagerie's public numbers, docs/model.md)
# The MJCF, relative to this file. Robot only: the scene adds the terrain.
mjcf: go1.xml
# The body carrying the free joint. Its frame is jumpcli's body frame: x forward, y left, z up.
trunk: trunk
# How the MJCF drives the joints: position (servos; the scene swaps each for a torque motor
# whose limit is the servo's forcerange) or motor (torque motors, limit = ctrlrange, gear 1).
actuators: position
# The Menagerie's joint damping (1 N m s/rad abduction, 2 hip and knee) stands in for its servos'
# derivative term: with torque motors it would cost 30 N m of a 23.7 N m motor at a 15 rad/s
# takeoff. The scene drops it (armature and friction loss stay); the controllers' own PD damps.
servo_damping: drop
# The keyframe of the standing pose (its joint angles; the trunk height is found from the feet).
stand_keyframe: home
# The legs, in the order of every per-leg array. Per leg: its name; the joints from the trunk
# outwards, abduction (about the trunk's x), hip and knee (about the trunk's y); and the foot,
# a sphere geom whose centre and radius give the contact point. Which side and end a leg is on
# comes from its hip position; joint directions and signs come from the model.
legs:
  - {name: FR, abduction: FR_hip_joint, hip: FR_thigh_joint, knee: FR_calf_joint, foot: FR}
  - {name: FL, abduction: FL_hip_joint, hip: FL_thigh_joint, knee: FL_calf_joint, foot: FL}
  - {name: RR, abduction: RR_hip_joint, hip: RR_thigh_joint, knee: RR_calf_joint, foot: RR}
  - {name: RL, abduction: RL_hip_joint, hip: RL_thigh_joint, knee: RL_calf_joint, foot: RL}
