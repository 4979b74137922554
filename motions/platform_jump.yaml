name: platform_jump
description: Jump onto a table 1.3x the standing height (0.38 m), 0.35 m ahead
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.45, 0.0]}
terrain:
  platforms:
    - {name: table, x: [0.28, 1.2], y: [-0.6, 0.6], height: 0.38}
reference: {gamma: 0.65}
