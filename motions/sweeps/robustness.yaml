name: robustness
description: >
  Robustness: seven bundled jumps (forward, spin, backflip, barrel roll, onto a platform, over a gap,
  a trot over a gap), each unperturbed and under one perturbation at a time: a push on the trunk of
  40 or 80 N along +x, -x, +y or -y for 50 ms from 0.1 s after the start of takeoff; mass x0.85 and
  x1.15; a 1.5 kg payload; inertia x1.2; ground friction 0.5; the state seen 1 and 2 ticks late;
  observation noise under three fixed seeds. The plan keeps the nominal model and the motion's
  friction; only the simulated robot changes. Controllers: open loop, VBOC on the one plan, and VBOC
  replanning through the takeoff (vboc-replan: each replan as soon as the one before is ready, its CPU time charged).
  `jumpcli bench --suite robustness` runs it.
motions: [forward_jump, spin180, backflip, barrel_roll, platform_jump, gap_jump, trot_gap]
controllers: [open-loop, vboc, vboc-replan]
# Every variant runs over these: the pushes' timing, and one seed for every case (noise aside, the runs
# draw nothing at random).
track:
  seed: 0
  push: {start_s: 0.1, duration_s: 0.05}
# One perturbation at a time. The part of a name before `/` is its kind: the benchmark's rows.
variants:
  none: {}
  push_40n/+x: {push: {force_n: 40, direction: [1, 0, 0]}}
  push_40n/-x: {push: {force_n: 40, direction: [-1, 0, 0]}}
  push_40n/+y: {push: {force_n: 40, direction: [0, 1, 0]}}
  push_40n/-y: {push: {force_n: 40, direction: [0, -1, 0]}}
  push_80n/+x: {push: {force_n: 80, direction: [1, 0, 0]}}
  push_80n/-x: {push: {force_n: 80, direction: [-1, 0, 0]}}
  push_80n/+y: {push: {force_n: 80, direction: [0, 1, 0]}}
  push_80n/-y: {push: {force_n: 80, direction: [0, -1, 0]}}
  mass_x0.85: {mass_scale: 0.85}
  mass_x1.15: {mass_scale: 1.15}
  payload_1.5kg: {payload_kg: 1.5}
  inertia_x1.2: {inertia_scale: 1.2}
  friction_0.5: {friction: 0.5}
  delay_1tick: {delay_ticks: 1}
  delay_2ticks: {delay_ticks: 2}
  # Per control tick, white Gaussian: a state estimator's errors, IMU attitude and gyro included.
  noise/seed1: {seed: 1, noise: {com_pos_m: 0.005, rot_rad: 0.01, com_vel_mps: 0.05, omega_radps: 0.05, foot_pos_m: 0.005}}
  noise/seed2: {seed: 2, noise: {com_pos_m: 0.005, rot_rad: 0.01, com_vel_mps: 0.05, omega_radps: 0.05, foot_pos_m: 0.005}}
  noise/seed3: {seed: 3, noise: {com_pos_m: 0.005, rot_rad: 0.01, com_vel_mps: 0.05, omega_radps: 0.05, foot_pos_m: 0.005}}
