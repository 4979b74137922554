<!--
  A Unitree Go1-class quadruped, authored for jumpcli with primitive geoms only.

  Numbers (masses, COMs, principal inertias and their axes, link offsets, joint ranges, torque
  limits, damping, armature, friction loss, servo gain) are the public facts of the MuJoCo
  Menagerie model unitree_go1/go1.xml (google-deepmind/mujoco_menagerie, Apache-2.0). The
  geometry drawn here is our own: boxes, cylinders, capsules and spheres instead of its meshes.
  Robot only: no floor. The scene builder adds the terrain, its friction and a light.

  Conventions are the Menagerie's, kept on purpose (they differ from our Mini Cheetah's):
  - trunk body "trunk" with a free joint; frames x forward, y left, z up; angles in radians.
  - leg order FR, FL, RR, RL; per leg the bodies XX_hip (abduction link), XX_thigh, XX_calf and
    the joints XX_hip_joint (abduction, about +x), XX_thigh_joint (hip, about +y),
    XX_calf_joint (knee, about +y, negative range: the knee points backwards when flexed).
  - position servos named XX_hip, XX_thigh, XX_calf (kp 100, force ranges 23.7 / 23.7 /
    35.55 N m); jumpcli's scene replaces them by torque motors with the force range as limit.
  - feet: a sphere geom and a site named FR, FL, RR, RL, 0.213 m below the knee.
  - keyframe "home": every leg at (0, 0.9, -1.8) rad.

  Every body has an explicit <inertial>, so geoms carry no mass. Left and right links mirror
  y: their COMs' y and their principal axes (inertia quaternions) are the Menagerie's per leg.
  The motors' rotors are not bodies here: their reflected inertia is each joint's armature.
  Units: SI.
-->
<mujoco model="go1">
  <!-- Radians: without this MJCF reads degrees. -->
  <compiler angle="radian" autolimits="true"/>

  <!--
    As for our Mini Cheetah, so that both robots are simulated alike: a 1 ms step (2 substeps
    per 2 ms control tick), implicitfast integration of the joint damping, and the elliptic
    cone (Coulomb's friction circle). The Menagerie's impratio 100 is left out: jumpcli's
    scenes set contact the same way for every robot.
  -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <!-- Hip and knee: damping 2 N m s/rad, armature 0.01 kg m^2, friction loss 0.2 N m. -->
    <joint axis="0 1 0" damping="2" armature="0.01" frictionloss="0.2"/>
    <!-- Robot geoms collide only with the terrain (terrain: contype 0, conaffinity 1): no
         self-collision. condim 3 and the Mini Cheetah's foot friction; the terrain geoms have
         priority 1, so the scene's friction is what the contact gets. -->
    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" rgba="0.3 0.3 0.35 1"/>
    <position kp="100" forcerange="-23.7 23.7"/>
    <default class="abduction">
      <joint axis="1 0 0" damping="1" range="-0.863 0.863"/>
      <position ctrlrange="-0.863 0.863"/>
    </default>
    <default class="hip">
      <joint range="-0.686 4.501"/>
      <position ctrlrange="-0.686 4.501"/>
    </default>
    <default class="knee">
      <joint range="-2.818 -0.888"/>
      <position ctrlrange="-2.818 -0.888" forcerange="-35.55 35.55"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.2 0.2 0.22 1"/>
    </default>
    <default class="thigh">
      <geom type="capsule" size="0.018" fromto="0 0 -0.025 0 0 -0.19" rgba="0.35 0.35 0.4 1"/>
    </default>
    <default class="calf">
      <geom type="capsule" size="0.011" fromto="0 0 -0.015 0 0 -0.195" rgba="0.35 0.35 0.4 1"/>
    </default>
    <default class="foot">
      <!-- Sphere centred 0.213 m below the knee, the site at its centre. -->
      <geom type="sphere" size="0.023" pos="0 0 -0.213" rgba="0.1 0.1 0.1 1"/>
      <site type="sphere" size="0.005" pos="0 0 -0.213"/>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.2878058465">
      <freejoint name="root"/>
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
                diaginertia="0.0716565 0.0630105 0.0168101"/>
      <!-- Body shell 0.38 x 0.14 x 0.114 m, ending at the abduction axes. -->
      <geom name="trunk" type="box" size="0.19 0.07 0.057" rgba="0.75 0.75 0.78 1"/>
      <!-- Front: the sensor head, drawn only. -->
      <geom name="head" class="visual" type="box" pos="0.2 0 0.005" size="0.012 0.055 0.045"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <!-- FR: front right leg. -->
      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <!-- The thigh motor, on the hip axis. -->
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.06 0" zaxis="0 1 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom name="FR_thigh" class="thigh"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom name="FR_calf" class="calf"/>
            <geom name="FR" class="foot"/>
            <site name="FR" class="foot"/>
          </body>
        </body>
      </body>

      <!-- FL: front left leg. -->
      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 0.06 0" zaxis="0 1 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom name="FL_thigh" class="thigh"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom name="FL_calf" class="calf"/>
            <geom name="FL" class="foot"/>
            <site name="FL" class="foot"/>
          </body>
        </body>
      </body>

      <!-- RR: rear right leg. -->
      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 -0.06 0" zaxis="0 1 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom name="RR_thigh" class="thigh"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom name="RR_calf" class="calf"/>
            <geom name="RR" class="foot"/>
            <site name="RR" class="foot"/>
          </body>
        </body>
      </body>

      <!-- RL: rear left leg. -->
      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 0.06 0" zaxis="0 1 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom name="RL_thigh" class="thigh"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom name="RL_calf" class="calf"/>
            <geom name="RL" class="foot"/>
            <site name="RL" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Position servos, ctrl in rad: torque kp (ctrl - q), clipped to the force range (N m).
         Leg-major, FR, FL, RR, RL x (abduction, hip, knee). -->
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <keyframe>
    <!-- Trunk height 2 x 0.213 cos(0.9) + 0.023 = 0.2878058465 m puts the sphere feet on z = 0
         (the Menagerie's 0.27 m would start them 1.8 cm into the floor). ctrl holds the pose. -->
    <key name="home"
         qpos="0 0 0.2878058465 1 0 0 0
               0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
