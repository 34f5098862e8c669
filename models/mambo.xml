<!--
  Parrot Mambo (73 g, SLAM camera configuration) for mambo-sim.

  Frames: the body frame is MuJoCo's usual forward-left-up (FLU) and the world is z-up.
  The paper (Wang et al., bounded UDE) writes its model in NED / FRD; mambo_sim/plant/frames.py is
  the only place where the two meet. Rotors follow the paper's "+" layout (eqs 1-4):
  rotor 1 front (+x_B), rotor 2 right (-y here, +y_B in FRD), rotor 3 back, rotor 4 left.

  Each actuator's control is the rotor's thrust f_k = h_F w_k^2 in newtons. Its gear carries
  the reaction torque tau_k = h_M w_k^2 = (h_M / h_F) f_k about the rotor axis, with the sign
  of eq (3): tau_psi (about z_B down) = tau_2 + tau_4 - tau_1 - tau_3, so about +z (up)
  rotors 1 and 3 push +h_M/h_F and rotors 2 and 4 push -h_M/h_F.
  Every value and its source: models/README.md.
-->
<mujoco model="Parrot Mambo">
  <compiler autolimits="true" angle="radian"/>

  <option timestep="0.001" integrator="RK4"/>

  <custom>
    <!-- Read by mambo_sim.model; nothing in Python keeps a second copy. -->
    <numeric name="h_F" data="4.72e-8"/>
    <numeric name="h_M" data="1.1393e-10"/>
    <numeric name="rotor_speed_min" data="372.03"/>
    <numeric name="rotor_speed_max" data="2630.67"/>
    <numeric name="propeller_inertia" data="1.0209e-7"/>
    <numeric name="arm_length" data="0.0624"/>
  </custom>

  <default>
    <default class="mambo">
      <geom mass="0"/>
      <site group="5"/>
      <general ctrlrange="0.00653277834648 0.32664404342808" gainprm="1" dyntype="none"
        biastype="none"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0"/>
        <default class="propeller">
          <geom type="cylinder" size="0.033 0.0008" rgba="0.15 0.15 0.15 0.6"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" type="box"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="mambo" pos="0 0 0.8" childclass="mambo">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.073" diaginertia="5.829e-5 7.169e-5 1.0e-4"/>
      <site name="imu" pos="0 0 0"/>
      <camera name="down" pos="0 0 -0.012" xyaxes="0 -1 0 1 0 0" fovy="60"/>
      <camera name="chase" pos="-0.6 0 0.3" xyaxes="0 -1 0 0.45 0 0.9" mode="trackcom"/>

      <geom name="hull" class="visual" type="box" size="0.035 0.03 0.012" rgba="0.85 0.1 0.1 1"/>
      <geom name="nose" class="visual" type="sphere" size="0.008" pos="0.035 0 0"
        rgba="1 1 1 1"/>
      <geom name="arm_x" class="visual" type="box" size="0.0624 0.004 0.003"
        pos="0 0 0.008" rgba="0.2 0.2 0.2 1"/>
      <geom name="arm_y" class="visual" type="box" size="0.004 0.0624 0.003"
        pos="0 0 0.008" rgba="0.2 0.2 0.2 1"/>
      <geom name="prop1" class="propeller" pos="0.0624 0 0.015876"/>
      <geom name="prop2" class="propeller" pos="0 -0.0624 0.015876"/>
      <geom name="prop3" class="propeller" pos="-0.0624 0 0.015876"/>
      <geom name="prop4" class="propeller" pos="0 0.0624 0.015876"/>
      <geom name="hull_collision" class="collision" size="0.09 0.09 0.016" pos="0 0 0.004"/>

      <site name="thrust1" pos="0.0624 0 0.015876"/>
      <site name="thrust2" pos="0 -0.0624 0.015876"/>
      <site name="thrust3" pos="-0.0624 0 0.015876"/>
      <site name="thrust4" pos="0 0.0624 0.015876"/>
    </body>
  </worldbody>

  <actuator>
    <general class="mambo" name="rotor1" site="thrust1" gear="0 0 1 0 0 0.002413771186440678"/>
    <general class="mambo" name="rotor2" site="thrust2" gear="0 0 1 0 0 -0.002413771186440678"/>
    <general class="mambo" name="rotor3" site="thrust3" gear="0 0 1 0 0 0.002413771186440678"/>
    <general class="mambo" name="rotor4" site="thrust4" gear="0 0 1 0 0 -0.002413771186440678"/>
  </actuator>

  <sensor>
    <gyro name="body_gyro" site="imu"/>
    <accelerometer name="body_linacc" site="imu"/>
    <framequat name="body_quat" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- ctrl = m g / 4 = 0.073 * 9.81 / 4 for the model's (default) gravity. -->
    <key name="hover" qpos="0 0 0.8 1 0 0 0" ctrl="0.1790325 0.1790325 0.1790325 0.1790325"/>
  </keyframe>
</mujoco>
