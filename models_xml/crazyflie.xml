<!-- Crazyflie 2.x quadrotor.
  Parameters and their sources:
  - mass 0.027 kg, diaginertia 1.4e-5 1.4e-5 2.17e-5 kg m^2: gym-pybullet-drones, assets/cf2x.urdf
    (chosen over Landry 2015's 1.6571710e-5 1.6655602e-5 2.9261652e-5 so that the model matches the
    widely used cf2x simulation).
  - arm 0.0397 m, rotors in X at (+-0.028, +-0.028) m: cf2x.urdf (arm / sqrt 2).
  - thrust 0 .. 0.149 N per rotor: kf * max_rpm^2 with kf = 3.16e-10 N/rpm^2 (cf2x.urdf), i.e.
    thrust-to-weight 2.25 (cf2x.urdf thrust2weight).
  - yaw reaction km/kf = 7.94e-12 / 3.16e-10 = 0.0251 m (cf2x.urdf), alternating sign so that equal
    thrusts give no yaw; the sign pattern is eq. (5)'s row tau_z = c (-1, 1, -1, 1).
  - rotor order follows eq. (5): rotor 1 at (-l, -l), 2 at (-l, +l), 3 at (+l, +l), 4 at (+l, -l).
  - physics step 2 ms, control step 20 ms (50 Hz): the custom numeric control_timestep below.
  Site/actuator layout after mujoco_menagerie skydio_x2/x2.xml. -->
<mujoco model="crazyflie">
  <include file="common/scene.xml"/>
  <compiler angle="radian"/>
  <option timestep="0.002" density="0" viscosity="0"/>

  <custom>
    <!-- mjlearn reads these; a new robot sets its own or inherits mjlearn's defaults. -->
    <numeric name="control_timestep" data="0.02"/>
    <numeric name="hover_height" data="1.0"/>
    <numeric name="flight_box" data="2.0 2.0 2.5"/>
    <numeric name="tilt_limit" data="0.7853981633974483"/>
    <numeric name="init_position_noise" data="0.05"/>
    <numeric name="init_angle_noise" data="0.05"/>
    <numeric name="init_velocity_noise" data="0.05"/>
    <numeric name="init_rate_noise" data="0.1"/>
    <numeric name="exploration_sigma" data="0.01"/>
    <numeric name="length_scale" data="0.05"/>
    <numeric name="episode_seconds" data="10.0"/>
    <numeric name="hover_bound" data="0.15"/>
  </custom>

  <asset>
    <!-- 0.25 m checks (texrepeat 2 per metre, 2 checks per texture): a few robot lengths each. -->
    <material name="floor" texture="grid" texuniform="true" texrepeat="2 2" reflectance="0"/>
  </asset>

  <worldbody>
    <!-- size[2] = 0.5: spacing of the render grid; a fine grid costs frames/s on software GL. -->
    <geom name="floor" type="plane" size="8 8 0.5" material="floor" contype="1" conaffinity="1"/>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <camera name="overview" pos="0.45 -0.45 1.25" xyaxes="0.707 0.707 0 -0.34 0.34 0.875" fovy="45"/>
    <body name="crazyflie" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="1.4e-5 1.4e-5 2.17e-5"/>
      <camera name="track" mode="trackcom" pos="0.25 -0.25 0.18" xyaxes="0.707 0.707 0 -0.38 0.38 0.84" fovy="45"/>
      <geom name="hull" type="box" size="0.015 0.015 0.005" material="frame" mass="0" contype="1" conaffinity="1"/>
      <geom name="arm_13" type="capsule" fromto="-0.028 -0.028 0 0.028 0.028 0" size="0.002" material="frame" mass="0" contype="0" conaffinity="0"/>
      <geom name="arm_24" type="capsule" fromto="-0.028 0.028 0 0.028 -0.028 0" size="0.002" material="frame" mass="0" contype="0" conaffinity="0"/>
      <geom name="prop_1" type="cylinder" pos="-0.028 -0.028 0.006" size="0.022 0.0008" material="back" mass="0" contype="0" conaffinity="0"/>
      <geom name="prop_2" type="cylinder" pos="-0.028 0.028 0.006" size="0.022 0.0008" material="back" mass="0" contype="0" conaffinity="0"/>
      <geom name="prop_3" type="cylinder" pos="0.028 0.028 0.006" size="0.022 0.0008" material="front" mass="0" contype="0" conaffinity="0"/>
      <geom name="prop_4" type="cylinder" pos="0.028 -0.028 0.006" size="0.022 0.0008" material="front" mass="0" contype="0" conaffinity="0"/>
      <site name="imu" pos="0 0 0" size="0.002" group="4"/>
      <site name="rotor_1" pos="-0.028 -0.028 0" size="0.003" group="4"/>
      <site name="rotor_2" pos="-0.028 0.028 0" size="0.003" group="4"/>
      <site name="rotor_3" pos="0.028 0.028 0" size="0.003" group="4"/>
      <site name="rotor_4" pos="0.028 -0.028 0" size="0.003" group="4"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="thrust_1" site="rotor_1" gear="0 0 1 0 0 -0.0251" ctrllimited="true" ctrlrange="0 0.149"/>
    <motor name="thrust_2" site="rotor_2" gear="0 0 1 0 0 0.0251" ctrllimited="true" ctrlrange="0 0.149"/>
    <motor name="thrust_3" site="rotor_3" gear="0 0 1 0 0 -0.0251" ctrllimited="true" ctrlrange="0 0.149"/>
    <motor name="thrust_4" site="rotor_4" gear="0 0 1 0 0 0.0251" ctrllimited="true" ctrlrange="0 0.149"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- ctrl = m g / 4 = 0.027 * 9.81 / 4; tests check it against the value derived from the model. -->
    <key name="hover" qpos="0 0 1 1 0 0 0" ctrl="0.0662175 0.0662175 0.0662175 0.0662175"/>
  </keyframe>
</mujoco>
