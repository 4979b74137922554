name: spin180
description: 180 deg yaw spin in place (the paper's Fig. 4)
gait: stand
landing: {target: [0.0, 0.0]}
rotation: {axis: yaw, angle_deg: 180}
