name: forward_jump
description: Static forward jump of 0.5 m from a crouch (the paper's Fig. 5 setting)
gait: stand
takeoff: {knots: 13, dt: 0.02}
landing: {target: [0.5, 0.0]}
tracking: {omega: 10, final_omega: 0.02}
