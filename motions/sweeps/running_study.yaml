name: running_study
description: >
  Trot jumps over gaps: run-up speeds 0.5-1.3 m/s times gap widths 0.15-0.75 m (up to and just past
  the widest the robot clears), the whole sequence (run-up, trigger planning from the measured state,
  jump, gait) with VBOC and open loop. The gap is 3.2 m ahead, far enough to run up to 1.3 m/s
  and plan before it.
base: trot_gap
controllers: [vboc, open-loop]
vary:
  initial.speed: [0.5, 0.7, 1.0, 1.3]
  obstacle.width: [0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75]
  obstacle.distance: [3.2]
