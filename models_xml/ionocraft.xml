<!-- Ionocraft: four electrohydrodynamic (EHD) thrusters, no yaw authority.
  Parameters and their sources:
  - mass 67 mg with IMU and flex board: Drew, Lambert, Pister et al., "Toward controlled flight of the
    ionocraft" (RA-L 2018) and the seed paper, section II.
  - diaginertia 5.5833e-10 5.5833e-10 1.1166e-9 kg m^2: a 1 cm flat plate of 67 mg (m a^2/12, m a^2/6).
    Not the rounded 1.1167e-9: a flat plate lies exactly on the bound Izz = Ixx + Iyy, and rounding Ixx
    down but Izz up breaks MuJoCo's check A + B >= C by 4e-14 (the model fails to compile).
  - thrusters at the corners of a 1 cm square, i.e. (+-0.005, +-0.005) m, pointing along body z.
  - force 0 .. 0.25 mN per thruster: seed paper, section II.B ("approximately 0.25 mN").
  - yaw gear exactly 0: EHD thrusters have no rotating mass, so no reaction torque (eq. 6).
  - thruster order follows eq. (6): 1 at (-l, -l), 2 at (-l, +l), 3 at (+l, +l), 4 at (+l, -l).
  - physics step 0.1 ms, control step 1 ms: Table I. -->
<mujoco model="ionocraft">
  <include file="common/scene.xml"/>
  <compiler angle="radian"/>
  <option timestep="0.0001" density="0" viscosity="0"/>

  <custom>
    <numeric name="control_timestep" data="0.001"/>
    <numeric name="hover_height" data="0.5"/>
    <numeric name="flight_box" data="0.5 0.5 0.45"/>
    <numeric name="tilt_limit" data="0.7853981633974483"/>
    <numeric name="init_position_noise" data="0.005"/>
    <numeric name="init_angle_noise" data="0.02"/>
    <numeric name="init_velocity_noise" data="0.005"/>
    <numeric name="init_rate_noise" data="0.05"/>
    <numeric name="exploration_sigma" data="2.5e-5"/>
    <numeric name="length_scale" data="0.01"/>
    <numeric name="episode_seconds" data="5.0"/>
    <numeric name="hover_bound" data="0.05"/>
    <!-- settings whose best value differs from the rule that derives it (mjlearn.robots.settings;
      `mjlearn robots` lists every setting and its source): Table I of Lambert et al. 2019, which the
      docs' results were measured with. Exploration: 25 episodes of 100 steps (2500 transitions). Every
      planner, the MPC flight's included: random shooting, N = 50, 20 steps (20 ms), sigma 25 uN, white
      noise, no offset-free correction, terminal cost or LQR guide. The derived MPC flight (MPPI, 7 steps,
      sigma 2.5 uN, the three on) held tuning seed 0 at 0.11 cm (0.43 cm with these) but took 15 ms per
      decision of a 1 ms control period (2 ms with these): docs/robots-and-tasks.md, "Derived settings". -->
    <numeric name="explore_transitions" data="2500"/>
    <numeric name="planner_samples" data="50"/>
    <numeric name="planner_horizon" data="20"/>
    <numeric name="planner_sigma" data="2.5e-5"/>
    <numeric name="planner_correlation" data="0"/>
    <text name="mpc_planner" data="random"/>
    <numeric name="mpc_samples" data="50"/>
    <numeric name="mpc_horizon" data="20"/>
    <numeric name="mpc_sigma" data="2.5e-5"/>
    <numeric name="offset_free" data="0"/>
    <numeric name="terminal_cost" data="0"/>
    <numeric name="lqr_guide" data="0"/>
  </custom>

  <visual>
    <!-- near clip ~0.35 mm (znear is a fraction of the model extent, ~0.7 m): cameras are cm away. -->
    <map znear="0.0005"/>
  </visual>

  <asset>
    <!-- 2.5 cm checks (texrepeat 20 per metre): the robot is 1 cm, a metre-scale floor would read as flat. -->
    <material name="floor" texture="grid" texuniform="true" texrepeat="20 20" reflectance="0"/>
  </asset>

  <worldbody>
    <!-- size[2] = 0.1: spacing of the render grid; a fine grid costs frames/s on software GL. -->
    <geom name="floor" type="plane" size="2 2 0.1" material="floor" contype="1" conaffinity="1"/>
    <light name="sun" pos="0 0 2" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <camera name="overview" pos="0.05 -0.05 0.53" xyaxes="0.707 0.707 0 -0.36 0.36 0.86" fovy="45"/>
    <body name="ionocraft" pos="0 0 0.5">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="6.7e-5" diaginertia="5.5833e-10 5.5833e-10 1.1166e-9"/>
      <camera name="track" mode="trackcom" pos="0.03 -0.03 0.02" xyaxes="0.707 0.707 0 -0.38 0.38 0.84" fovy="45"/>
      <geom name="board" type="box" size="0.005 0.005 0.0003" material="board" mass="0" contype="1" conaffinity="1"/>
      <geom name="imu_chip" type="box" pos="0 0 0.0005" size="0.0012 0.0012 0.0002" material="frame" mass="0" contype="0" conaffinity="0"/>
      <geom name="emitter_1" type="box" pos="-0.0025 -0.0025 0.0006" size="0.002 0.002 0.0003" material="back" mass="0" contype="0" conaffinity="0"/>
      <geom name="emitter_2" type="box" pos="-0.0025 0.0025 0.0006" size="0.002 0.002 0.0003" material="back" mass="0" contype="0" conaffinity="0"/>
      <geom name="emitter_3" type="box" pos="0.0025 0.0025 0.0006" size="0.002 0.002 0.0003" material="front" mass="0" contype="0" conaffinity="0"/>
      <geom name="emitter_4" type="box" pos="0.0025 -0.0025 0.0006" size="0.002 0.002 0.0003" material="front" mass="0" contype="0" conaffinity="0"/>
      <site name="imu" pos="0 0 0" size="0.0005" group="4"/>
      <site name="thruster_1" pos="-0.005 -0.005 0" size="0.0005" group="4"/>
      <site name="thruster_2" pos="-0.005 0.005 0" size="0.0005" group="4"/>
      <site name="thruster_3" pos="0.005 0.005 0" size="0.0005" group="4"/>
      <site name="thruster_4" pos="0.005 -0.005 0" size="0.0005" group="4"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="thrust_1" site="thruster_1" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 0.00025"/>
    <motor name="thrust_2" site="thruster_2" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 0.00025"/>
    <motor name="thrust_3" site="thruster_3" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 0.00025"/>
    <motor name="thrust_4" site="thruster_4" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 0.00025"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- ctrl = m g / 4 = 6.7e-5 * 9.81 / 4; tests check it against the value derived from the model. -->
    <key name="hover" qpos="0 0 0.5 1 0 0 0" ctrl="1.643175e-4 1.643175e-4 1.643175e-4 1.643175e-4"/>
  </keyframe>
</mujoco>
