name: barrel_roll
description: Barrel roll in place, a full 360 deg turn about the roll axis
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.0, 0.0]}
rotation: {axis: roll, angle_deg: 360}
reference: {gamma: 0.6}
