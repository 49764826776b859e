<!--
  An ANYmal-class quadruped written for dapper from primitives (no third-party meshes).
  Public ANYmal C facts it follows: about 45 kg in all with a 19.2 kg trunk, hip abduction/adduction (HAA)
  joints at (±0.30, ±0.10) m, thigh 0.285 m, shank 0.33 m, foot sphere r 0.03 m, standing height about 0.55 m.
  The hips sit 0.04 m below the trunk centre so that the trunk can reach 0.65 m with bent knees.
  Joint order is LF, RF, LH, RH, each HAA (axis x), HFE (axis y), KFE (axis y); front knees point backward,
  hind knees forward. Position actuators at Kp 200 (Kp 80 lets the robot sag) and joint damping 12: with the
  damping of 4 that the probe used, the trunk surged and yawed on its compliant legs (speed std 0.24 m/s, heading
  error 10-28 deg after 2.5 s at zero action); 12 damps both (0.15 m/s, 3 deg) at some cost in speed.
  Only the ground collides with the robot (no self-collisions); the feet are separate bodies so that touch
  sensors tell foot contacts from contacts of the trunk, thighs and shanks.
-->
<mujoco model="dapper_quadruped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" iterations="4" ls_iterations="6" solver="Newton" cone="pyramidal" impratio="1"
          integrator="Euler"/>
  <size memory="4M"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.88" rgb2="0.93 0.95 0.98" width="256"
             height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.68 0.71 0.74" width="512"
             height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
    <material name="trunk" rgba="0.93 0.55 0.13 1"/>
    <material name="leg" rgba="0.22 0.24 0.27 1"/>
    <material name="foot" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <default>
    <joint damping="12" armature="0.02" frictionloss="0"/>
    <position kp="200" forcerange="-80 80" ctrlrange="-6.28 6.28"/>
    <geom contype="0" conaffinity="1" condim="3" friction="0.8 0.02 0.01" solref="0.02 1" solimp="0.9 0.95 0.001"/>
    <site type="sphere" rgba="0 0 0 0" group="5"/>
    <default class="hip">
      <geom type="cylinder" size="0.05 0.04" euler="0 1.5708 0" material="leg" contype="0" conaffinity="0"
            mass="2.8"/>
    </default>
    <default class="thigh">
      <geom type="capsule" fromto="0 0 0 0 0 -0.285" size="0.04" material="leg" mass="3.1"/>
    </default>
    <default class="shank">
      <geom type="capsule" fromto="0 0 0 0 0 -0.26" size="0.025" material="leg" mass="0.45"/>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.03" material="foot" mass="0.15" friction="1.0 0.02 0.01" priority="1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0"/>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.5 0.5 0.5"/>

    <body name="trunk" pos="0 0 0.55">
      <freejoint name="root"/>
      <geom name="trunk" type="box" size="0.28 0.11 0.075" material="trunk" mass="19.2"/>
      <geom name="head" type="box" size="0.03 0.08 0.04" pos="0.30 0 0.02" rgba="0.15 0.15 0.15 1" contype="0"
            conaffinity="0" mass="0.01"/>
      <site name="trunk_touch" type="box" size="0.3 0.13 0.095"/>

      <body name="LF_hip" pos="0.30 0.10 -0.04">
        <joint name="LF_HAA" axis="1 0 0"/>
        <geom class="hip"/>
        <body name="LF_thigh" pos="0 0.08 0">
          <joint name="LF_HFE" axis="0 1 0"/>
          <geom name="LF_thigh" class="thigh"/>
          <site name="LF_thigh_touch" type="capsule" fromto="0 0 0 0 0 -0.285" size="0.05"/>
          <body name="LF_shank" pos="0 0 -0.285">
            <joint name="LF_KFE" axis="0 1 0"/>
            <geom name="LF_shank" class="shank"/>
            <site name="LF_shank_touch" type="capsule" fromto="0 0 0 0 0 -0.26" size="0.035"/>
            <body name="LF_foot" pos="0 0 -0.33">
              <geom name="LF_foot" class="foot"/>
              <site name="LF_foot" size="0.04"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RF_hip" pos="0.30 -0.10 -0.04">
        <joint name="RF_HAA" axis="1 0 0"/>
        <geom class="hip"/>
        <body name="RF_thigh" pos="0 -0.08 0">
          <joint name="RF_HFE" axis="0 1 0"/>
          <geom name="RF_thigh" class="thigh"/>
          <site name="RF_thigh_touch" type="capsule" fromto="0 0 0 0 0 -0.285" size="0.05"/>
          <body name="RF_shank" pos="0 0 -0.285">
            <joint name="RF_KFE" axis="0 1 0"/>
            <geom name="RF_shank" class="shank"/>
            <site name="RF_shank_touch" type="capsule" fromto="0 0 0 0 0 -0.26" size="0.035"/>
            <body name="RF_foot" pos="0 0 -0.33">
              <geom name="RF_foot" class="foot"/>
              <site name="RF_foot" size="0.04"/>
            </body>
          </body>
        </body>
      </body>

      <body name="LH_hip" pos="-0.30 0.10 -0.04">
        <joint name="LH_HAA" axis="1 0 0"/>
        <geom class="hip"/>
        <body name="LH_thigh" pos="0 0.08 0">
          <joint name="LH_HFE" axis="0 1 0"/>
          <geom name="LH_thigh" class="thigh"/>
          <site name="LH_thigh_touch" type="capsule" fromto="0 0 0 0 0 -0.285" size="0.05"/>
          <body name="LH_shank" pos="0 0 -0.285">
            <joint name="LH_KFE" axis="0 1 0"/>
            <geom name="LH_shank" class="shank"/>
            <site name="LH_shank_touch" type="capsule" fromto="0 0 0 0 0 -0.26" size="0.035"/>
            <body name="LH_foot" pos="0 0 -0.33">
              <geom name="LH_foot" class="foot"/>
              <site name="LH_foot" size="0.04"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RH_hip" pos="-0.30 -0.10 -0.04">
        <joint name="RH_HAA" axis="1 0 0"/>
        <geom class="hip"/>
        <body name="RH_thigh" pos="0 -0.08 0">
          <joint name="RH_HFE" axis="0 1 0"/>
          <geom name="RH_thigh" class="thigh"/>
          <site name="RH_thigh_touch" type="capsule" fromto="0 0 0 0 0 -0.285" size="0.05"/>
          <body name="RH_shank" pos="0 0 -0.285">
            <joint name="RH_KFE" axis="0 1 0"/>
            <geom name="RH_shank" class="shank"/>
            <site name="RH_shank_touch" type="capsule" fromto="0 0 0 0 0 -0.26" size="0.035"/>
            <body name="RH_foot" pos="0 0 -0.33">
              <geom name="RH_foot" class="foot"/>
              <site name="RH_foot" size="0.04"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="LF_HAA" joint="LF_HAA"/>
    <position name="LF_HFE" joint="LF_HFE"/>
    <position name="LF_KFE" joint="LF_KFE"/>
    <position name="RF_HAA" joint="RF_HAA"/>
    <position name="RF_HFE" joint="RF_HFE"/>
    <position name="RF_KFE" joint="RF_KFE"/>
    <position name="LH_HAA" joint="LH_HAA"/>
    <position name="LH_HFE" joint="LH_HFE"/>
    <position name="LH_KFE" joint="LH_KFE"/>
    <position name="RH_HAA" joint="RH_HAA"/>
    <position name="RH_HFE" joint="RH_HFE"/>
    <position name="RH_KFE" joint="RH_KFE"/>
  </actuator>

  <sensor>
    <touch name="LF_foot" site="LF_foot"/>
    <touch name="RF_foot" site="RF_foot"/>
    <touch name="LH_foot" site="LH_foot"/>
    <touch name="RH_foot" site="RH_foot"/>
    <touch name="trunk" site="trunk_touch"/>
    <touch name="LF_thigh" site="LF_thigh_touch"/>
    <touch name="RF_thigh" site="RF_thigh_touch"/>
    <touch name="LH_thigh" site="LH_thigh_touch"/>
    <touch name="RH_thigh" site="RH_thigh_touch"/>
    <touch name="LF_shank" site="LF_shank_touch"/>
    <touch name="RF_shank" site="RF_shank_touch"/>
    <touch name="LH_shank" site="LH_shank_touch"/>
    <touch name="RH_shank" site="RH_shank_touch"/>
  </sensor>
</mujoco>
