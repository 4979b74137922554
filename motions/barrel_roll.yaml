name: barrel_roll
description: Barrel roll in place, a full 360 deg turn about the roll axis, the spin built up over the last 40 % of the takeoff
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.0, 0.0]}
rotation: {axis: roll, angle_deg: 360, onset: 0.6}
reference: {gamma: 0.6}
tracking: {omega: 10, final_omega: 0.02}
