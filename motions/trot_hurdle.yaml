name: trot_hurdle
description: Running jump out of a trot at 1.3 m/s over a 14 cm hurdle (the paper's Fig. 1)
gait: trot
takeoff: {knots: 17, dt: 0.025}
initial: {speed: 1.3}
landing: {target: [1.3, 0.0]}
terrain:
  hurdles:
    - {name: hurdle, x: [0.78, 0.82], y: [-0.6, 0.6], height: 0.14}
