name: paper_study
description: >
  The paper's Fig. 5 study: 40 static jumps to landing targets spread over the range the
  robot reaches (forward, lateral and diagonal, 8 distances x 5 directions), beta -0.1,
  gamma 0.45, tracked with VBOC and open loop.
base: forward_jump
controllers: [vboc, open-loop]
targets:
  distances: [0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
  directions_deg: [0, 45, -45, 90, -90]
vary:
  reference.beta: [-0.1]
  reference.gamma: [0.45]
