# The test model's robot file (tests/models/mesh_quadruped.xml): the Mini Cheetah's conventions, a mesh trunk.
name: mesh_quadruped
description: test model, a Mini-Cheetah-like quadruped whose trunk is an inline mesh
mjcf: mesh_quadruped.xml
trunk: trunk
actuators: motor
stand_keyframe: stand
legs:
  - {name: FR, abduction: FR_abad, hip: FR_hip, knee: FR_knee, foot: FR_foot}
  - {name: FL, abduction: FL_abad, hip: FL_hip, knee: FL_knee, foot: FL_foot}
  - {name: HR, abduction: HR_abad, hip: HR_hip, knee: HR_knee, foot: HR_foot}
  - {name: HL, abduction: HL_abad, hip: HL_hip, knee: HL_knee, foot: HL_foot}
