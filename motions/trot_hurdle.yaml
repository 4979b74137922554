name: trot_hurdle
description: Running jump out of a trot at 1.3 m/s over a 14 cm hurdle (the paper's Fig. 1)
gait: trot
initial: {speed: 1.3}
obstacle: {kind: hurdle, distance: 3.3, width: 0.04, height: 0.14, land_past: 0.40}
landing: {target: [1.7, 0.0]}
