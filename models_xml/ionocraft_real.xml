<!-- Ionocraft, realistic: the body of ionocraft.xml (same mass, inertia, thrusters, force range, zero yaw
  gear: see that file for their sources) flown as the seed paper's section VI describes the hardware
  setup ("a 9-axis IMU ... at 100Hz with low measured noise", "updating the MPC once per 10ms"), with
  the imperfections of a real one.
  - control step 10 ms (physics 0.1 ms as Table I), thrust held between decisions: section VI's MPC
    rate. control_latency 1 (10 ms): the decision on a measurement taken at t, computed off-board within
    the 10 ms period, reaches the thrusters at the next step: our bound, not a measurement.
  - Thruster lag: first-order filter (dyntype="filter", dynprm = tau), tau = 2 ms, an argued upper
    bound, not a measurement: no Ionocraft paper (Drew, Lambert, Pister et al., RA-L 2018; Drew's 2018
    dissertation, UCB/EECS-2018-164) reports a thrust time constant. EHD thrust is the reaction to the
    corona's ion current, which follows the voltage within the ions' transit time across a sub-millimetre
    gap at hundreds of m/s (microseconds); what lags is the tethered high-voltage drive. 2 ms lets that
    drive settle within a fifth of the 10 ms control step, and is 20 physics steps (the filter's
    integration stays within 2 % of the exact exponential).
  - IMU: section VI names a 9-axis IMU at 100 Hz without its part number; the values are those of the
    9-axis MEMS IMU class of that size, TDK InvenSense MPU-9250 (data sheet PS-MPU-9250A-01): gyro total
    RMS noise 0.1 deg/s (0.00175 rad/s), initial zero-rate offset +-5 deg/s (0.087 rad/s); accelerometer
    total RMS noise 8 mg (0.078 m/s^2), zero-g offset +-60 mg (x, y) and +-80 mg (z) (0.59, 0.59,
    0.78 m/s^2). The per-episode bias std is the data sheet's offset. imu_rate 100 Hz. Roll/pitch/yaw
    from the IMU: tilt from the accelerometer, 0.078 / 9.81 = 0.008 rad.
  - Full-state observation: position std 0.5 mm from motion capture (a quarter of the < 2 mm dynamic
    error of Merriaux et al., Sensors 2017); a 67 mg, 1 cm robot carries no marker constellation, so its
    attitude is the IMU's (0.008 rad) and its velocity a lab estimator's, 0.005 m/s (our estimate, not a
    citation); body rates are the gyro's with its bias calibrated out (noise only).
  - Attitude filter: the controller reads roll, pitch and yaw from an onboard complementary filter that
    integrates the gyro and corrects towards the absolute attitude above (mocap or accelerometer) with
    attitude_filter_tau = 0.5 s, not each raw reading (mjlearn.attitude_filter). The Crazyflie firmware's
    Mahony filter (sensfusion6.c, Kp = 0.4 /s) corrects over 2.5 s; 0.5 s is our choice, five times
    faster and so noisier. The raw reading's white noise becomes correlated noise of
    std = noise x sqrt((1 - a) / (1 + a)), a = tau / (tau + period): 0.80 mrad at 100 Hz.
  - Per-episode randomisation (relative, uniform): mass +-3 %, inertia +-5 %, each thruster's gain
    +-3 % and time constant +-10 %: our assumptions; no source gives a distribution.
  - exploration_sigma 10 uN, 0.4 x Table I's 25 uN: held for 10 ms instead of 1 ms, 25 uN of noise
    tips the PID-held robot over within ~0.15 s.
  Mass, hover thrust and the mixer are derived from the compiled model; the hover keyframe sets the
  activations to the hover thrust, so it stays an equilibrium. -->
<mujoco model="ionocraft_real">
  <include file="common/scene.xml"/>
  <compiler angle="radian"/>
  <option timestep="0.0001" density="0" viscosity="0"/>

  <custom>
    <numeric name="control_timestep" data="0.01"/>
    <numeric name="hover_height" data="0.5"/>
    <numeric name="flight_box" data="0.5 0.5 0.45"/>
    <numeric name="tilt_limit" data="0.7853981633974483"/>
    <numeric name="init_position_noise" data="0.005"/>
    <numeric name="init_angle_noise" data="0.02"/>
    <numeric name="init_velocity_noise" data="0.005"/>
    <numeric name="init_rate_noise" data="0.05"/>
    <numeric name="exploration_sigma" data="1e-5"/>
    <numeric name="length_scale" data="0.01"/>
    <numeric name="episode_seconds" data="5.0"/>
    <numeric name="hover_bound" data="0.05"/>
    <!-- realism (see the comment at the top; mjlearn.robots.params documents every key) -->
    <numeric name="control_latency" data="1"/>
    <numeric name="imu_rate" data="100"/>
    <numeric name="gyro_noise" data="0.00175 0.00175 0.00175"/>
    <numeric name="gyro_bias" data="0.087 0.087 0.087"/>
    <numeric name="accel_noise" data="0.078 0.078 0.078"/>
    <numeric name="accel_bias" data="0.59 0.59 0.78"/>
    <numeric name="imu_attitude_noise" data="0.008"/>
    <numeric name="mocap_position_noise" data="0.0005"/>
    <numeric name="mocap_velocity_noise" data="0.005"/>
    <numeric name="mocap_attitude_noise" data="0.008"/>
    <numeric name="attitude_filter_tau" data="0.5"/>
    <numeric name="mass_range" data="-0.03 0.03"/>
    <numeric name="inertia_range" data="-0.05 0.05"/>
    <numeric name="thrust_gain_range" data="-0.03 0.03"/>
    <numeric name="motor_tau_range" data="-0.1 0.1"/>
    <!-- settings whose best value differs from the rule that derives it (mjlearn.robots.settings;
      `mjlearn robots` lists every setting and its source). Measured on seeds 0-9 (docs/notebook/2026-12-14-tuning-seeds.md):
      - exploration in episodes of 10 steps (0.1 s each, as the ideal's 100 steps of 1 ms): the PID does not
        hold x-y, and 100-step episodes of 10 ms drift out of the flight box; 1000 transitions (10 s): with
        2.5 s no learned model holds any seed, with 5 s least squares tips over in 2 of 10.
      - MPPI for every planner, 10 steps (100 ms), N = 50 (Table I's) and sigma 2.5 uN (one control step of
        10 ms turns a 2.5 uN thrust difference into 0.2 rad/s of body rate); 15 steps let least squares
        stray or tip in 3 of 10 seeds, 10 steps none (0.32-0.65 cm); no terminal cost and no LQR guide (the
        settings measured, before those existed).
      - the oracle integrates 1 ms steps (10 per control step, not 100: position error 0.13 mm over 150 ms
        against the exact oracle, and 10x cheaper). -->
    <numeric name="explore_steps" data="10"/>
    <numeric name="explore_transitions" data="1000"/>
    <text name="planner" data="mppi"/>
    <numeric name="planner_samples" data="50"/>
    <numeric name="planner_horizon" data="10"/>
    <numeric name="planner_sigma" data="2.5e-6"/>
    <numeric name="mpc_samples" data="50"/>
    <numeric name="mpc_horizon" data="10"/>
    <numeric name="mpc_sigma" data="2.5e-6"/>
    <numeric name="terminal_cost" data="0"/>
    <numeric name="lqr_guide" data="0"/>
    <numeric name="oracle_physics_steps" data="10"/>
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
    <general name="thrust_1" site="thruster_1" gear="0 0 1 0 0 0" dyntype="filter" dynprm="0.002"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.00025"/>
    <general name="thrust_2" site="thruster_2" gear="0 0 1 0 0 0" dyntype="filter" dynprm="0.002"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.00025"/>
    <general name="thrust_3" site="thruster_3" gear="0 0 1 0 0 0" dyntype="filter" dynprm="0.002"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.00025"/>
    <general name="thrust_4" site="thruster_4" gear="0 0 1 0 0 0" dyntype="filter" dynprm="0.002"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.00025"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- ctrl = act = m g / 4 = 6.7e-5 * 9.81 / 4 (thrusters at steady state); tests check it against the model. -->
    <key name="hover" qpos="0 0 0.5 1 0 0 0" ctrl="1.643175e-4 1.643175e-4 1.643175e-4 1.643175e-4" act="1.643175e-4 1.643175e-4 1.643175e-4 1.643175e-4"/>
  </keyframe>
</mujoco>
