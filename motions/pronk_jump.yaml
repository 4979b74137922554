name: pronk_jump
description: Running jump out of a pronk at 1.3 m/s, landing 1.0 m ahead
gait: pronk
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.3}
landing: {target: [1.0, 0.0]}
