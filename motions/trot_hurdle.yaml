name: trot_hurdle
description: Running jump out of a trot at 1.3 m/s over a 14 cm hurdle (the paper's Fig. 1)
gait: trot
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.3}
obstacle: {kind: hurdle, distance: 3.3, width: 0.04, height: 0.14, land_past: 0.40}
landing: {target: [1.7, 0.0]}
reference: {beta: -0.05, gamma: 0.4}
weights: {foot: 100000, landing_pos: 20000}
tracking: {omega: 30, final_omega: 0.02, pos: 30, vel: 3}
