name: bound_platform
description: Running jump out of a bound at 1.0 m/s onto a 16 cm platform
gait: bound
initial: {speed: 1.0}
obstacle: {kind: platform, distance: 3.0, width: 2.0, height: 0.16, land_past: 0.30}
landing: {target: [1.2, 0.0]}
