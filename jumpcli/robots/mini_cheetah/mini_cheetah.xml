<!--
  MIT Mini Cheetah (original robot: 0.19 / 0.062 / 0.209 m), authored for jumpcli from
  docs/model.md (its values and sources); MH = Cheetah-Software common/include/Dynamics/MiniCheetah.h.
  Robot only: no floor. jumpcli/sim/simulation.py builds the scene (ground, gaps, boxes, friction).

  Frames: trunk x forward, y left, z up. Leg order FR, FL, HR, HL (its robot.yaml).
  Link frames are not rotated: MH's hip frame is turned by pi about z, so its thigh COM and
  inertia are rewritten here in the un-rotated frame. Right legs mirror y (Ixy, Iyz flip sign).
  Every body has an explicit <inertial>, so geoms carry no mass.
  Joint signs (MIT's): hip and knee turn about body -y, so positive hip swings the foot
  forward and positive knee flexes (the knee points backwards).
  Rotors (0.055 kg each) are welded bodies where MH puts them: abad rotor on the trunk at
  (+-0.125, +-0.049, 0), hip rotor on the abad link at y 0.04, knee rotor on the thigh at the
  hip axis (the knee motor sits coaxial with the hip motor and drives the knee by a linkage).
  With these the whole-robot inertia at stand is docs/model.md's diag(0.074, 0.258, 0.298).
  Their reflected inertia through the gearbox is each joint's armature (N^2 x 63e-6).
  Thigh inertia: MH's [1983 245 13; 245 2103 1.5; 13 1.5 408]e-6 (un-rotated: Ixz -13, Iyz -1.5)
  has principal moments (408, 1791, 2295)e-6, which break the triangle inequality A + B >= C
  that every real body satisfies, and MuJoCo rejects it. We keep its principal axes and lower
  the largest moment to 2198e-6 (just under 408 + 1791). MuJoCo's balanceinertia would instead
  set all three moments to their mean, quadrupling Izz.
  Units: SI, angles in radians.
-->
<mujoco model="mini_cheetah">
  <!-- Radians: without this MJCF reads degrees and a range of +-2.6 would mean +-0.045 rad. -->
  <compiler angle="radian" autolimits="true"/>

  <!--
    1 ms step: 2 substeps per 2 ms control tick, a twentieth of the default contact time
    constant (20 ms; MuJoCo wants at least two steps per time constant), so landings are
    resolved. On the bundled jumps the landing points stayed within 4 mm (VBOC; open loop 1 cm)
    of a 0.25 ms step's, about as close as a 0.5 ms step's, at a half and a quarter of their
    cost. implicitfast integrates the velocity-dependent forces (joint damping) implicitly,
    stable at the cost of one Euler step; RK4 costs four evaluations per step and buys no
    accuracy across contact events, which are not smooth.
    Elliptic cone: Coulomb's friction circle. MuJoCo's pyramidal cone with condim 3 allows only
    the diamond |fx| + |fy| <= mu fz, smaller than the planner's square |fx|, |fy| <= mu fz.
  -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <joint damping="0.01" frictionloss="0.2"/>
    <!-- Robot geoms collide only with the terrain (terrain: contype 0, conaffinity 1): no
         self-collision, as in MIT's simulator. A leg cannot hit its own parent links, and
         leg-on-leg contact is left out too. -->
    <geom contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" rgba="0.3 0.3 0.35 1"/>
    <motor ctrllimited="true" forcelimited="true" gear="1"/>
    <default class="abad">
      <joint axis="1 0 0" range="-1.5 1.5" armature="0.002268"/>
      <motor ctrlrange="-17 17" forcerange="-17 17"/>
    </default>
    <default class="hip">
      <joint axis="0 -1 0" range="-2.6 2.6" armature="0.002268"/>
      <motor ctrlrange="-17 17" forcerange="-17 17"/>
    </default>
    <default class="knee">
      <!-- One-way knee: MIT's controllers keep the knee >= 0.3 rad, so the stop is there and
           the leg cannot snap through straight; 2.7 rad is the folded pose. -->
      <joint axis="0 -1 0" range="0.3 2.7" armature="0.005484"/>
      <motor ctrlrange="-26 26" forcerange="-26 26"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.55 0.55 0.6 1"/>
    </default>
    <default class="leg_collision">
      <geom rgba="0.75 0.2 0.2 1"/>
    </default>
    <default class="foot">
      <!-- Sphere centred 0.195 m below the knee, where MIT's point foot is. -->
      <geom type="sphere" size="0.019" rgba="0.1 0.1 0.1 1"/>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.3004695">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="3.3" diaginertia="0.011253 0.036203 0.042673"/>
      <geom name="trunk" type="box" size="0.19 0.049 0.05" rgba="0.25 0.25 0.3 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <!-- FR: front right leg. -->
      <body name="FR_abad_rotor" pos="0.125 -0.049 0">
        <inertial pos="0 0 0" mass="0.055" diaginertia="63e-6 33e-6 33e-6"/>
      </body>
      <body name="FR_abad" pos="0.19 -0.049 0">
        <joint name="FR_abad" class="abad"/>
        <inertial pos="0 -0.036 0" mass="0.54" fullinertia="381e-6 560e-6 444e-6 -58e-6 0.45e-6 -0.95e-6"/>
        <geom class="visual" type="cylinder" size="0.042 0.03" pos="0 -0.03 0" zaxis="0 1 0"/>
        <body name="FR_hip_rotor" pos="0 -0.04 0">
          <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
        </body>
        <body name="FR_thigh" pos="0 -0.062 0">
          <joint name="FR_hip" class="hip"/>
          <inertial pos="0 0.016 -0.02" mass="0.634" fullinertia="1946.00e-6 2042.93e-6 408.00e-6 -197.86e-6 -12.71e-6 1.13e-6"/>
          <geom class="leg_collision" type="capsule" size="0.016" fromto="0 0 -0.03 0 0 -0.185"/>
          <body name="FR_knee_rotor" pos="0 0 0">
            <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
          </body>
          <body name="FR_shank" pos="0 -0.004 -0.209">
            <joint name="FR_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="leg_collision" type="capsule" size="0.01" fromto="0 0 -0.015 0 0 -0.165"/>
            <geom name="FR_foot" class="foot" pos="0 0 -0.195"/>
            <site name="FR_foot" pos="0 0 -0.195" size="0.005"/>
          </body>
        </body>
      </body>
      <!-- FL: front left leg. -->
      <body name="FL_abad_rotor" pos="0.125 0.049 0">
        <inertial pos="0 0 0" mass="0.055" diaginertia="63e-6 33e-6 33e-6"/>
      </body>
      <body name="FL_abad" pos="0.19 0.049 0">
        <joint name="FL_abad" class="abad"/>
        <inertial pos="0 0.036 0" mass="0.54" fullinertia="381e-6 560e-6 444e-6 58e-6 0.45e-6 0.95e-6"/>
        <geom class="visual" type="cylinder" size="0.042 0.03" pos="0 0.03 0" zaxis="0 1 0"/>
        <body name="FL_hip_rotor" pos="0 0.04 0">
          <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
        </body>
        <body name="FL_thigh" pos="0 0.062 0">
          <joint name="FL_hip" class="hip"/>
          <inertial pos="0 -0.016 -0.02" mass="0.634" fullinertia="1946.00e-6 2042.93e-6 408.00e-6 197.86e-6 -12.71e-6 -1.13e-6"/>
          <geom class="leg_collision" type="capsule" size="0.016" fromto="0 0 -0.03 0 0 -0.185"/>
          <body name="FL_knee_rotor" pos="0 0 0">
            <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
          </body>
          <body name="FL_shank" pos="0 0.004 -0.209">
            <joint name="FL_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="leg_collision" type="capsule" size="0.01" fromto="0 0 -0.015 0 0 -0.165"/>
            <geom name="FL_foot" class="foot" pos="0 0 -0.195"/>
            <site name="FL_foot" pos="0 0 -0.195" size="0.005"/>
          </body>
        </body>
      </body>
      <!-- HR: hind right leg. -->
      <body name="HR_abad_rotor" pos="-0.125 -0.049 0">
        <inertial pos="0 0 0" mass="0.055" diaginertia="63e-6 33e-6 33e-6"/>
      </body>
      <body name="HR_abad" pos="-0.19 -0.049 0">
        <joint name="HR_abad" class="abad"/>
        <inertial pos="0 -0.036 0" mass="0.54" fullinertia="381e-6 560e-6 444e-6 -58e-6 0.45e-6 -0.95e-6"/>
        <geom class="visual" type="cylinder" size="0.042 0.03" pos="0 -0.03 0" zaxis="0 1 0"/>
        <body name="HR_hip_rotor" pos="0 -0.04 0">
          <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
        </body>
        <body name="HR_thigh" pos="0 -0.062 0">
          <joint name="HR_hip" class="hip"/>
          <inertial pos="0 0.016 -0.02" mass="0.634" fullinertia="1946.00e-6 2042.93e-6 408.00e-6 -197.86e-6 -12.71e-6 1.13e-6"/>
          <geom class="leg_collision" type="capsule" size="0.016" fromto="0 0 -0.03 0 0 -0.185"/>
          <body name="HR_knee_rotor" pos="0 0 0">
            <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
          </body>
          <body name="HR_shank" pos="0 -0.004 -0.209">
            <joint name="HR_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="leg_collision" type="capsule" size="0.01" fromto="0 0 -0.015 0 0 -0.165"/>
            <geom name="HR_foot" class="foot" pos="0 0 -0.195"/>
            <site name="HR_foot" pos="0 0 -0.195" size="0.005"/>
          </body>
        </body>
      </body>
      <!-- HL: hind left leg. -->
      <body name="HL_abad_rotor" pos="-0.125 0.049 0">
        <inertial pos="0 0 0" mass="0.055" diaginertia="63e-6 33e-6 33e-6"/>
      </body>
      <body name="HL_abad" pos="-0.19 0.049 0">
        <joint name="HL_abad" class="abad"/>
        <inertial pos="0 0.036 0" mass="0.54" fullinertia="381e-6 560e-6 444e-6 58e-6 0.45e-6 0.95e-6"/>
        <geom class="visual" type="cylinder" size="0.042 0.03" pos="0 0.03 0" zaxis="0 1 0"/>
        <body name="HL_hip_rotor" pos="0 0.04 0">
          <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
        </body>
        <body name="HL_thigh" pos="0 0.062 0">
          <joint name="HL_hip" class="hip"/>
          <inertial pos="0 -0.016 -0.02" mass="0.634" fullinertia="1946.00e-6 2042.93e-6 408.00e-6 197.86e-6 -12.71e-6 -1.13e-6"/>
          <geom class="leg_collision" type="capsule" size="0.016" fromto="0 0 -0.03 0 0 -0.185"/>
          <body name="HL_knee_rotor" pos="0 0 0">
            <inertial pos="0 0 0" mass="0.055" diaginertia="33e-6 63e-6 33e-6"/>
          </body>
          <body name="HL_shank" pos="0 0.004 -0.209">
            <joint name="HL_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="leg_collision" type="capsule" size="0.01" fromto="0 0 -0.015 0 0 -0.165"/>
            <geom name="HL_foot" class="foot" pos="0 0 -0.195"/>
            <site name="HL_foot" pos="0 0 -0.195" size="0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Joint torques in N m, leg-major (FR, FL, HR, HL) x (abad, hip, knee); limits are MIT's
         hardware clamp 17 / 17 / 26 N m. -->
    <motor name="FR_abad" joint="FR_abad" class="abad"/>
    <motor name="FR_hip" joint="FR_hip" class="hip"/>
    <motor name="FR_knee" joint="FR_knee" class="knee"/>
    <motor name="FL_abad" joint="FL_abad" class="abad"/>
    <motor name="FL_hip" joint="FL_hip" class="hip"/>
    <motor name="FL_knee" joint="FL_knee" class="knee"/>
    <motor name="HR_abad" joint="HR_abad" class="abad"/>
    <motor name="HR_hip" joint="HR_hip" class="hip"/>
    <motor name="HR_knee" joint="HR_knee" class="knee"/>
    <motor name="HL_abad" joint="HL_abad" class="abad"/>
    <motor name="HL_hip" joint="HL_hip" class="hip"/>
    <motor name="HL_knee" joint="HL_knee" class="knee"/>
  </actuator>

  <keyframe>
    <!-- Trunk height 0.404 cos(0.8) + 0.019 = 0.3004695 m puts the sphere feet on z = 0. -->
    <key name="stand"
         qpos="0 0 0.3004695 1 0 0 0
               0 -0.8 1.6  0 -0.8 1.6  0 -0.8 1.6  0 -0.8 1.6"/>
  </keyframe>
</mujoco>
