name: flip
description: The design card's flip, a backflip in place (-360 deg about pitch), from the defaults alone
gait: stand
landing: {target: [0.0, 0.0]}
rotation: {axis: pitch, angle_deg: -360}
