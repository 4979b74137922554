# Written by `python -m jumpcli.generalisation` (seed 2026, 64 motions): do not edit by hand.
name: generalisation
description: '64 motions drawn with seed 2026 over what a user would write, each with
  only the keys that define it (the defaults choose the rest): static jumps in every
  direction with yaw, flips, barrel rolls, onto and off platforms, across gaps, and
  running jumps from a pronk, bound or trot over gaps, hurdles and onto platforms.'
controllers: [vboc, open-loop]
motions:
- name: g000_jump
  description: 0.13 m at 50 deg, yaw 0 deg
  landing:
    target: [0.08, 0.1]
- name: g001_jump
  description: 0.26 m at -52 deg, yaw 0 deg
  landing:
    target: [0.16, -0.21]
- name: g002_jump
  description: 0.63 m at -116 deg, yaw 0 deg
  landing:
    target: [-0.28, -0.57]
- name: g003_jump
  description: 0.21 m at 168 deg, yaw 0 deg
  landing:
    target: [-0.2, 0.04]
- name: g004_jump
  description: 0.45 m at 91 deg, yaw 0 deg
  landing:
    target: [-0.01, 0.45]
- name: g005_flip
  description: front flip, 0.13 m of travel
  landing:
    target: [0.13, 0.0]
  rotation: {axis: pitch, angle_deg: 360.0}
- name: g006_flip
  description: front flip, 0.00 m of travel
  landing:
    target: [0.0, 0.0]
  rotation: {axis: pitch, angle_deg: 360.0}
- name: g007_roll
  description: barrel roll -360 deg, 0.16 m of travel
  landing:
    target: [0.16, 0.0]
  rotation: {axis: roll, angle_deg: -360.0}
- name: g008_roll
  description: barrel roll -360 deg, 0.00 m of travel
  landing:
    target: [0.0, -0.0]
  rotation: {axis: roll, angle_deg: -360.0}
- name: g009_platform_on
  description: onto a 0.19 m box 0.30 m ahead
  landing:
    target: [0.53, 0.0]
  terrain:
    platforms:
    - name: box
      x: [0.3, 1.3]
      y: [-0.6, 0.6]
      height: 0.19
- name: g010_platform_off
  description: off a 0.22 m box, 0.34 m beyond
  landing:
    target: [0.59, 0.0]
  terrain:
    platforms:
    - name: box
      x: [-0.6, 0.24]
      y: [-0.6, 0.6]
      height: 0.22
  rotation: {axis: yaw, angle_deg: 180.0}
- name: g011_gap
  description: across a 0.44 m gap
  landing:
    target: [1.0, 0.0]
  terrain:
    gaps:
    - name: gap
      x: [0.28, 0.72]
- name: g012_run_gap
  description: trot at 1.26 m/s over a 0.35 m gap
  gait: trot
  initial: {speed: 1.26}
  obstacle: {kind: gap, distance: 3.2, width: 0.35}
  landing:
    target: [1.59, 0.0]
- name: g013_run_gap
  description: bound at 0.76 m/s over a 0.39 m gap
  gait: bound
  initial: {speed: 0.76}
  obstacle: {kind: gap, distance: 3.2, width: 0.39}
  landing:
    target: [1.4, 0.0]
- name: g014_run_hurdle
  description: trot at 0.71 m/s over a 0.12 m hurdle
  gait: trot
  initial: {speed: 0.71}
  obstacle: {kind: hurdle, distance: 3.2, height: 0.12}
  landing:
    target: [1.23, 0.0]
- name: g015_run_platform
  description: bound at 0.96 m/s over onto a 0.07 m platform
  gait: bound
  initial: {speed: 0.96}
  obstacle: {kind: platform, distance: 3.2, height: 0.07}
  landing:
    target: [1.27, 0.0]
- name: g016_jump
  description: 0.38 m at 44 deg, yaw 0 deg
  landing:
    target: [0.28, 0.27]
- name: g017_jump
  description: 0.29 m at -2 deg, yaw 0 deg
  landing:
    target: [0.29, -0.01]
- name: g018_jump
  description: 0.47 m at 28 deg, yaw 0 deg
  landing:
    target: [0.42, 0.22]
- name: g019_jump
  description: 0.00 m at 106 deg, yaw 0 deg
  landing:
    target: [-0.0, 0.0]
- name: g020_jump
  description: 0.23 m at -0 deg, yaw 291 deg
  landing:
    target: [0.23, -0.0]
  rotation: {axis: yaw, angle_deg: 291.0}
- name: g021_flip
  description: backflip, 0.06 m of travel
  landing:
    target: [-0.06, 0.0]
  rotation: {axis: pitch, angle_deg: -360.0}
- name: g022_flip
  description: backflip, 0.13 m of travel
  landing:
    target: [-0.13, 0.0]
  rotation: {axis: pitch, angle_deg: -360.0}
- name: g023_roll
  description: barrel roll -360 deg, 0.15 m of travel
  landing:
    target: [0.15, 0.0]
  rotation: {axis: roll, angle_deg: -360.0}
- name: g024_roll
  description: barrel roll +360 deg, 0.27 m of travel
  landing:
    target: [0.0, 0.27]
  rotation: {axis: roll, angle_deg: 360.0}
- name: g025_platform_on
  description: onto a 0.13 m box 0.39 m ahead
  landing:
    target: [0.6, 0.0]
  terrain:
    platforms:
    - name: box
      x: [0.39, 1.39]
      y: [-0.6, 0.6]
      height: 0.13
- name: g026_platform_off
  description: off a 0.16 m box, 0.40 m beyond
  landing:
    target: [0.63, 0.0]
  terrain:
    platforms:
    - name: box
      x: [-0.6, 0.23]
      y: [-0.6, 0.6]
      height: 0.16
- name: g027_gap
  description: across a 0.23 m gap
  landing:
    target: [0.79, 0.0]
  terrain:
    gaps:
    - name: gap
      x: [0.25, 0.48]
- name: g028_run_gap
  description: bound at 0.89 m/s over a 0.36 m gap
  gait: bound
  initial: {speed: 0.89}
  obstacle: {kind: gap, distance: 3.2, width: 0.36}
  landing:
    target: [1.49, 0.0]
- name: g029_run_gap
  description: bound at 1.23 m/s over a 0.22 m gap
  gait: bound
  initial: {speed: 1.23}
  obstacle: {kind: gap, distance: 3.2, width: 0.22}
  landing:
    target: [1.58, 0.0]
- name: g030_run_hurdle
  description: trot at 1.13 m/s over a 0.11 m hurdle
  gait: trot
  initial: {speed: 1.13}
  obstacle: {kind: hurdle, distance: 3.2, height: 0.11}
  landing:
    target: [1.51, 0.0]
- name: g031_run_platform
  description: pronk at 1.23 m/s over onto a 0.08 m platform
  gait: pronk
  initial: {speed: 1.23}
  obstacle: {kind: platform, distance: 3.2, height: 0.08}
  landing:
    target: [1.34, 0.0]
- name: g032_jump
  description: 0.57 m at -131 deg, yaw 0 deg
  landing:
    target: [-0.38, -0.43]
- name: g033_jump
  description: 0.28 m at 96 deg, yaw 77 deg
  landing:
    target: [-0.03, 0.28]
  rotation: {axis: yaw, angle_deg: 77.0}
- name: g034_jump
  description: 0.60 m at 46 deg, yaw 112 deg
  landing:
    target: [0.42, 0.43]
  rotation: {axis: yaw, angle_deg: 112.0}
- name: g035_jump
  description: 0.24 m at 61 deg, yaw -158 deg
  landing:
    target: [0.12, 0.21]
  rotation: {axis: yaw, angle_deg: -158.0}
- name: g036_jump
  description: 0.02 m at -150 deg, yaw 0 deg
  landing:
    target: [-0.02, -0.01]
- name: g037_flip
  description: front flip, 0.00 m of travel
  landing:
    target: [0.0, 0.0]
  rotation: {axis: pitch, angle_deg: 360.0}
- name: g038_flip
  description: front flip, 0.27 m of travel
  landing:
    target: [0.27, 0.0]
  rotation: {axis: pitch, angle_deg: 360.0}
- name: g039_roll
  description: barrel roll +360 deg, 0.13 m of travel
  landing:
    target: [0.0, 0.13]
  rotation: {axis: roll, angle_deg: 360.0}
- name: g040_roll
  description: barrel roll -360 deg, 0.00 m of travel
  landing:
    target: [0.0, 0.0]
  rotation: {axis: roll, angle_deg: -360.0}
- name: g041_platform_on
  description: onto a 0.26 m box 0.32 m ahead
  landing:
    target: [0.6, 0.0]
  terrain:
    platforms:
    - name: box
      x: [0.32, 1.32]
      y: [-0.6, 0.6]
      height: 0.26
- name: g042_platform_off
  description: off a 0.29 m box, 0.41 m beyond
  landing:
    target: [0.68, 0.0]
  terrain:
    platforms:
    - name: box
      x: [-0.6, 0.27]
      y: [-0.6, 0.6]
      height: 0.29
- name: g043_gap
  description: across a 0.26 m gap
  landing:
    target: [0.87, 0.0]
  terrain:
    gaps:
    - name: gap
      x: [0.28, 0.55]
- name: g044_run_gap
  description: bound at 1.17 m/s over a 0.27 m gap
  gait: bound
  initial: {speed: 1.17}
  obstacle: {kind: gap, distance: 3.2, width: 0.27}
  landing:
    target: [1.54, 0.0]
- name: g045_run_gap
  description: bound at 0.83 m/s over a 0.19 m gap
  gait: bound
  initial: {speed: 0.83}
  obstacle: {kind: gap, distance: 3.2, width: 0.19}
  landing:
    target: [1.24, 0.0]
- name: g046_run_hurdle
  description: bound at 1.27 m/s over a 0.07 m hurdle
  gait: bound
  initial: {speed: 1.27}
  obstacle: {kind: hurdle, distance: 3.2, height: 0.07}
  landing:
    target: [1.43, 0.0]
- name: g047_run_platform
  description: bound at 0.58 m/s over onto a 0.08 m platform
  gait: bound
  initial: {speed: 0.58}
  obstacle: {kind: platform, distance: 3.2, height: 0.08}
  landing:
    target: [1.16, 0.0]
- name: g048_jump
  description: 0.22 m at 31 deg, yaw 121 deg
  landing:
    target: [0.19, 0.11]
  rotation: {axis: yaw, angle_deg: 121.0}
- name: g049_jump
  description: 0.09 m at 104 deg, yaw 0 deg
  landing:
    target: [-0.02, 0.09]
- name: g050_jump
  description: 0.13 m at 93 deg, yaw 0 deg
  landing:
    target: [-0.01, 0.13]
- name: g051_jump
  description: 0.31 m at -93 deg, yaw 0 deg
  landing:
    target: [-0.02, -0.31]
- name: g052_jump
  description: 0.26 m at -164 deg, yaw 0 deg
  landing:
    target: [-0.25, -0.07]
- name: g053_flip
  description: backflip, 0.00 m of travel
  landing:
    target: [-0.0, 0.0]
  rotation: {axis: pitch, angle_deg: -360.0}
- name: g054_flip
  description: front flip, 0.10 m of travel
  landing:
    target: [0.1, 0.0]
  rotation: {axis: pitch, angle_deg: 360.0}
- name: g055_roll
  description: barrel roll -360 deg, 0.19 m of travel
  landing:
    target: [0.0, -0.19]
  rotation: {axis: roll, angle_deg: -360.0}
- name: g056_roll
  description: barrel roll +360 deg, 0.07 m of travel
  landing:
    target: [0.0, 0.07]
  rotation: {axis: roll, angle_deg: 360.0}
- name: g057_platform_on
  description: onto a 0.13 m box 0.37 m ahead
  landing:
    target: [0.62, 0.0]
  terrain:
    platforms:
    - name: box
      x: [0.37, 1.37]
      y: [-0.6, 0.6]
      height: 0.13
- name: g058_platform_off
  description: off a 0.24 m box, 0.43 m beyond
  landing:
    target: [0.7, 0.0]
  terrain:
    platforms:
    - name: box
      x: [-0.6, 0.27]
      y: [-0.6, 0.6]
      height: 0.24
- name: g059_gap
  description: across a 0.28 m gap
  landing:
    target: [0.89, 0.0]
  terrain:
    gaps:
    - name: gap
      x: [0.28, 0.56]
- name: g060_run_gap
  description: trot at 0.56 m/s over a 0.38 m gap
  gait: trot
  initial: {speed: 0.56}
  obstacle: {kind: gap, distance: 3.2, width: 0.38}
  landing:
    target: [1.31, 0.0]
- name: g061_run_gap
  description: bound at 0.94 m/s over a 0.31 m gap
  gait: bound
  initial: {speed: 0.94}
  obstacle: {kind: gap, distance: 3.2, width: 0.31}
  landing:
    target: [1.46, 0.0]
- name: g062_run_hurdle
  description: pronk at 1.01 m/s over a 0.10 m hurdle
  gait: pronk
  initial: {speed: 1.01}
  obstacle: {kind: hurdle, distance: 3.2, height: 0.1}
  landing:
    target: [1.52, 0.0]
- name: g063_run_platform
  description: bound at 0.73 m/s over onto a 0.09 m platform
  gait: bound
  initial: {speed: 0.73}
  obstacle: {kind: platform, distance: 3.2, height: 0.09}
  landing:
    target: [1.19, 0.0]
