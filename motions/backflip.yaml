name: backflip
description: Backflip in place, a full -360 deg turn about the pitch axis
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.0, 0.0]}
rotation: {axis: pitch, angle_deg: -360}
reference: {gamma: 0.6}
tracking: {omega: 10, final_omega: 0.02}
