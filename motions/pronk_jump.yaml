name: pronk_jump
description: Running jump out of a pronk at 1.3 m/s over a mark on the ground, landing 1.0 m from the takeoff start
gait: pronk
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.3}
obstacle: {kind: none, distance: 2.8, land_past: 0.30}
landing: {target: [1.0, 0.0]}
reference: {beta: -0.05, gamma: 0.4}
weights: {foot: 100000}
tracking: {omega: 30, final_omega: 0.02, pos: 30, vel: 3, force: 0.002}
