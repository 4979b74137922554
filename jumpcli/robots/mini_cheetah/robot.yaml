# A robot for jumpcli: what its MJCF cannot tell. Everything else (masses, inertias, hip
# positions, link lengths, reach, joint and torque limits, stand height, gains, force bounds)
# is derived from the compiled model.

# Name shown in tables and recorded in plan and rollout files; `robot: mini_cheetah` and
# `--robot mini_cheetah` choose this bundled robot.
name: mini_cheetah
description: MIT Mini Cheetah (our MJCF from MIT's published values, docs/model.md)
# The MJCF, relative to this file. Robot only: the scene adds the terrain.
mjcf: mini_cheetah.xml
# The body carrying the free joint. Its frame is jumpcli's body frame: x forward, y left, z up.
trunk: trunk
# How the MJCF drives the joints: position (servos; the scene swaps each for a torque motor
# whose limit is the servo's forcerange) or motor (torque motors, limit = ctrlrange, gear 1).
actuators: motor
# The keyframe of the standing pose (its joint angles; the trunk height is found from the feet).
stand_keyframe: stand
# The legs, in the order of every per-leg array. Per leg: its name; the joints from the trunk
# outwards, abduction (about the trunk's x), hip and knee (about the trunk's y); and the foot,
# a sphere geom whose centre and radius give the contact point. Which side and end a leg is on
# comes from its hip position; joint directions and signs come from the model.
legs:
  - {name: FR, abduction: FR_abad, hip: FR_hip, knee: FR_knee, foot: FR_foot}
  - {name: FL, abduction: FL_abad, hip: FL_hip, knee: FL_knee, foot: FL_foot}
  - {name: HR, abduction: HR_abad, hip: HR_hip, knee: HR_knee, foot: HR_foot}
  - {name: HL, abduction: HL_abad, hip: HL_hip, knee: HL_knee, foot: HL_foot}
