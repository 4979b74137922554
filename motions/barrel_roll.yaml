name: barrel_roll
description: Barrel roll in place, a full 360 deg turn about the roll axis
gait: stand
landing: {target: [0.0, 0.0]}
rotation: {axis: roll, angle_deg: 360}
