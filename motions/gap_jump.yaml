name: gap_jump
description: Jump across a 0.42 m gap, wider than the 0.38 m body
gait: stand
landing: {target: [0.95, 0.0]}
terrain:
  gaps:
    - {name: gap, x: [0.28, 0.70]}
