name: pronk_jump
description: Running jump out of a pronk at 1.3 m/s over a mark on the ground, landing 1.0 m from the takeoff start
gait: pronk
initial: {speed: 1.3}
obstacle: {kind: none, distance: 2.8, land_past: 0.30}
landing: {target: [1.0, 0.0]}
