name: forward_jump
description: Static forward jump of 0.5 m from a crouch (the paper's Fig. 5 setting)
gait: stand
landing: {target: [0.5, 0.0]}
