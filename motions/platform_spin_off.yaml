name: platform_spin_off
description: Spinning jump (180 deg yaw) off a 26 cm platform onto the ground 0.33 m beyond its edge
gait: stand
landing: {target: [0.6, 0.0]}
rotation: {axis: yaw, angle_deg: 180}
terrain:
  platforms:
    - {name: platform, x: [-0.6, 0.27], y: [-0.6, 0.6], height: 0.26}
