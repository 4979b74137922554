name: trot_gap
description: Running jump out of a trot at 1.0 m/s over a 25 cm gap (the paper's Fig. 6)
gait: trot
initial: {speed: 1.0}
obstacle: {kind: gap, distance: 2.8, width: 0.25, land_past: 0.30}
landing: {target: [1.3, 0.0]}
