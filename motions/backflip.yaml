name: backflip
description: Backflip in place, a full -360 deg turn about the pitch axis
gait: stand
landing: {target: [0.0, 0.0]}
rotation: {axis: pitch, angle_deg: -360}
