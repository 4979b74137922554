name: trot_hurdle
description: Running jump out of a trot at 1.3 m/s over a 14 cm hurdle (the paper's Fig. 1)
gait: trot
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.3}
obstacle: {kind: hurdle, distance: 2.9, width: 0.04, height: 0.14, land_past: 0.48}
landing: {target: [1.3, 0.0]}
tracking: {omega: 10, final_omega: 0.02}
