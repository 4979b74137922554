name: running_study
description: >
  Trot jumps over gaps: run-up speeds 0.5-1.3 m/s times gap widths up to 0.35 m, the whole
  sequence (run-up, trigger planning from the measured state, jump, gait) with VBOC and open loop.
base: trot_gap
controllers: [vboc, open-loop]
vary:
  initial.speed: [0.5, 0.7, 1.0, 1.3]
  obstacle.width: [0.15, 0.25, 0.35]
