<!--
  Test model: a small quadruped with the Mini Cheetah's conventions (jumpcli/model/mini_cheetah.xml:
  legs FR, FL, HR, HL; joints {leg}_abad about +x, {leg}_hip and {leg}_knee about -y with a positive
  knee range; gear-1 motors named like their joints; foot spheres and sites {leg}_foot; keyframe
  "stand") whose trunk, collision and drawing alike, is a mesh given inline: a box tapering towards
  the nose (8 vertices, 12 outward-facing triangles), no external file. It exists to show that a
  model with a mesh geom loads, is simulated and is drawn; its numbers are round Mini-Cheetah-like
  ones, not a real robot's. Every body has an explicit <inertial>, so the mesh carries no mass.
  Robot only: no floor. Units: SI, angles in radians.
-->
<mujoco model="mesh_quadruped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <asset>
    <!-- Rear face 0.098 x 0.1 m at x = -0.19, nose face 0.07 x 0.07 m at x = +0.19. -->
    <mesh name="trunk_shell"
          vertex="-0.19 -0.049 -0.05  -0.19 0.049 -0.05  -0.19 0.049 0.05  -0.19 -0.049 0.05
                   0.19 -0.035 -0.035  0.19 0.035 -0.035  0.19 0.035 0.035  0.19 -0.035 0.035"
          face="0 2 1  0 3 2  4 5 6  4 6 7  0 1 5  0 5 4  3 6 2  3 7 6  0 7 3  0 4 7  1 2 6  1 6 5"/>
  </asset>

  <default>
    <joint damping="0.01" frictionloss="0.2"/>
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
      <joint axis="0 -1 0" range="0.3 2.7" armature="0.005484"/>
      <motor ctrlrange="-26 26" forcerange="-26 26"/>
    </default>
    <default class="thigh">
      <geom type="capsule" size="0.016" fromto="0 0 -0.03 0 0 -0.185" rgba="0.75 0.2 0.2 1"/>
    </default>
    <default class="shank">
      <geom type="capsule" size="0.01" fromto="0 0 -0.015 0 0 -0.165" rgba="0.75 0.2 0.2 1"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.019" pos="0 0 -0.195" rgba="0.1 0.1 0.1 1"/>
      <site size="0.005" pos="0 0 -0.195"/>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.3004695">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="3.3" diaginertia="0.011253 0.036203 0.042673"/>
      <geom name="trunk" type="mesh" mesh="trunk_shell" rgba="0.25 0.25 0.3 1"/>
      <body name="FR_abad" pos="0.19 -0.049 0">
        <joint name="FR_abad" class="abad"/>
        <inertial pos="0 -0.036 0" mass="0.54" diaginertia="381e-6 560e-6 444e-6"/>
        <body name="FR_thigh" pos="0 -0.062 0">
          <joint name="FR_hip" class="hip"/>
          <inertial pos="0 0.016 -0.02" mass="0.634" diaginertia="0.002 0.002 0.0004"/>
          <geom class="thigh"/>
          <body name="FR_shank" pos="0 0 -0.209">
            <joint name="FR_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="shank"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" class="foot"/>
          </body>
        </body>
      </body>
      <body name="FL_abad" pos="0.19 0.049 0">
        <joint name="FL_abad" class="abad"/>
        <inertial pos="0 0.036 0" mass="0.54" diaginertia="381e-6 560e-6 444e-6"/>
        <body name="FL_thigh" pos="0 0.062 0">
          <joint name="FL_hip" class="hip"/>
          <inertial pos="0 -0.016 -0.02" mass="0.634" diaginertia="0.002 0.002 0.0004"/>
          <geom class="thigh"/>
          <body name="FL_shank" pos="0 0 -0.209">
            <joint name="FL_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="shank"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" class="foot"/>
          </body>
        </body>
      </body>
      <body name="HR_abad" pos="-0.19 -0.049 0">
        <joint name="HR_abad" class="abad"/>
        <inertial pos="0 -0.036 0" mass="0.54" diaginertia="381e-6 560e-6 444e-6"/>
        <body name="HR_thigh" pos="0 -0.062 0">
          <joint name="HR_hip" class="hip"/>
          <inertial pos="0 0.016 -0.02" mass="0.634" diaginertia="0.002 0.002 0.0004"/>
          <geom class="thigh"/>
          <body name="HR_shank" pos="0 0 -0.209">
            <joint name="HR_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="shank"/>
            <geom name="HR_foot" class="foot"/>
            <site name="HR_foot" class="foot"/>
          </body>
        </body>
      </body>
      <body name="HL_abad" pos="-0.19 0.049 0">
        <joint name="HL_abad" class="abad"/>
        <inertial pos="0 0.036 0" mass="0.54" diaginertia="381e-6 560e-6 444e-6"/>
        <body name="HL_thigh" pos="0 0.062 0">
          <joint name="HL_hip" class="hip"/>
          <inertial pos="0 -0.016 -0.02" mass="0.634" diaginertia="0.002 0.002 0.0004"/>
          <geom class="thigh"/>
          <body name="HL_shank" pos="0 0 -0.209">
            <joint name="HL_knee" class="knee"/>
            <inertial pos="0 0 -0.061" mass="0.064" diaginertia="245e-6 248e-6 6e-6"/>
            <geom class="shank"/>
            <geom name="HL_foot" class="foot"/>
            <site name="HL_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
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
