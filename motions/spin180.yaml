name: spin180
description: 180 deg yaw spin in place (the paper's Fig. 4)
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.0, 0.0]}
rotation: {axis: yaw, angle_deg: 180}
tracking: {omega: 10, final_omega: 0.02}
