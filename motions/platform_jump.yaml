name: platform_jump
description: Jump onto a table 1.3x the standing height (0.38 m) whose edge is 0.4 m ahead
gait: stand
landing: {target: [0.65, 0.0]}
terrain:
  platforms:
    - {name: table, x: [0.40, 1.3], y: [-0.6, 0.6], height: 0.38}
