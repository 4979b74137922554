name: bound_platform
description: Running jump out of a bound at 1.0 m/s onto a 16 cm platform
gait: bound
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.0}
landing: {target: [1.2, 0.0]}
terrain:
  platforms:
    - {name: platform, x: [0.9, 2.5], y: [-0.8, 0.8], height: 0.16}
