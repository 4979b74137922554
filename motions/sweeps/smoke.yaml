name: smoke
description: >
  Two cases: one 0.3 m forward jump under VBOC and open loop. A quick check that a batch plans,
  simulates and summarises; CI runs it from the installed wheel.
base: forward_jump
controllers: [vboc, open-loop]
vary:
  landing.target: [[0.3, 0.0]]
