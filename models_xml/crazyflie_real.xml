<!-- Crazyflie 2.x, realistic: the body of crazyflie.xml (same mass, inertia, rotors, thrust range, gear:
  see that file for their sources) with the imperfections of a real one, each value cited below.
  - Motor lag: each thrust actuator is a first-order filter on the commanded thrust (MuJoCo activation
    dynamics, dyntype="filter", dynprm = tau), so the lag lives in MuJoCo's state (data.act) and the oracle
    integrates it too. tau = 0.069 s: the rising RPM time constant identified for the Crazyflie 2.1 by
    Eschmann, Albani, Loianno, "Data-Driven System Identification of Quadrotors Subject to Motor Delays"
    (IROS 2024, arXiv:2404.07837), as shipped in their rl_tools l2f crazyflie parameters (0.069 s rising,
    0.114 s falling; their earlier "Learning to Fly in Seconds" used 0.15 s). Foerster, "System
    Identification of the Crazyflie 2.0 Nano Quadrocopter" (ETH bachelor thesis, 2015) models the same
    motors' transfer function as first order. MuJoCo's filter has one tau: the rising one is taken, the
    lag a controller asking for more thrust meets. Near hover thrust ~ rpm^2 follows rpm with the same
    time constant.
  - control_latency 1 (20 ms): a base-station MPC flying over the radio link, as Lambert et al., "Low
    Level Control of a Quadrotor with Deep Model-Based Reinforcement Learning" (RA-L 2019) do at 50 Hz;
    they needed past states and actions in the model to fly. One whole control step is our bound for
    measurement-to-motor time of such a link, not a number from that paper.
  - IMU: Bosch BMI088 (the Crazyflie 2.1's IMU), data sheet BST-BMI088-DS001: gyro noise density
    0.014 deg/s/sqrt(Hz), zero-rate offset +-1 deg/s; accelerometer noise density 175 ug/sqrt(Hz) (x, y),
    190 ug/sqrt(Hz) (z), zero-g offset +-20 mg. Per reading std = density x sqrt(1.11 f_c) over the
    firmware's second-order low-pass filters (crazyflie-firmware sensors_bmi088: gyro f_c 80 Hz, accel
    30 Hz): gyro 0.0023 rad/s, accel 0.0099 / 0.0099 / 0.0108 m/s^2. The per-episode bias std is the data
    sheet's typical offset: 0.0175 rad/s, 0.196 m/s^2. imu_rate 500 Hz: the physics rate (the chip
    samples faster; the simulation cannot). Roll/pitch/yaw from the IMU: tilt from the accelerometer,
    0.0099 / 9.81 = 0.001 rad.
  - Motion capture (the full-state observation): position std 0.5 mm, a quarter of the < 2 mm dynamic
    error Merriaux et al., "A Study of Vicon System Positioning Performance" (Sensors 2017) measured
    (static variability < 0.025 mm); attitude from markers 5 cm apart: sqrt(2) x 0.5 mm / 50 mm =
    0.014 rad; velocity 0.01 m/s, what a lab's estimator (mocap fused with the IMU, as the Crazyflie's
    onboard Kalman filter does) gives: our estimate, not a citation. Body rates are the gyro's, bias
    calibrated out at start-up as the firmware does (noise only).
  - Attitude filter: the controller reads roll, pitch and yaw from an onboard complementary filter that
    integrates the gyro and corrects towards the absolute attitude above (mocap or accelerometer) with
    attitude_filter_tau = 0.5 s, not each raw reading (mjlearn.attitude_filter). The Crazyflie firmware's
    Mahony filter (sensfusion6.c, Kp = 0.4 /s) corrects over 2.5 s; 0.5 s is our choice, five times
    faster and so noisier. The raw reading's white noise becomes correlated noise of
    std = noise x sqrt((1 - a) / (1 + a)), a = tau / (tau + period): 1.96 mrad at the 20 ms mocap
    period.
  - Per-episode randomisation (relative, uniform): mass +-3 % (batteries and decks differ by ~1 g of
    27 g), inertia +-5 %, each motor's thrust gain +-3 % and time constant +-10 % (motor and propeller
    wear): our assumptions; no source gives a distribution.
  - exploration_sigma 5 mN, half the ideal's: with the motors' lag and the link's latency the PID cannot
    hold 10 mN of per-step noise (all 15 exploration episodes of the stack tipped over within 1.7 s).
  Everything mjlearn derives (mass, hover thrust, mixer) comes from the compiled model as for the ideal
  robot; the hover keyframe sets the activations to the hover thrust, so it stays an equilibrium. -->
<mujoco model="crazyflie_real">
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
    <numeric name="exploration_sigma" data="0.005"/>
    <numeric name="length_scale" data="0.05"/>
    <numeric name="episode_seconds" data="10.0"/>
    <numeric name="hover_bound" data="0.15"/>
    <!-- realism (see the comment at the top; mjlearn.robots.params documents every key) -->
    <numeric name="control_latency" data="1"/>
    <numeric name="imu_rate" data="500"/>
    <numeric name="gyro_noise" data="0.0023 0.0023 0.0023"/>
    <numeric name="gyro_bias" data="0.0175 0.0175 0.0175"/>
    <numeric name="accel_noise" data="0.0099 0.0099 0.0108"/>
    <numeric name="accel_bias" data="0.196 0.196 0.196"/>
    <numeric name="imu_attitude_noise" data="0.001"/>
    <numeric name="mocap_position_noise" data="0.0005"/>
    <numeric name="mocap_velocity_noise" data="0.01"/>
    <numeric name="mocap_attitude_noise" data="0.014"/>
    <numeric name="attitude_filter_tau" data="0.5"/>
    <numeric name="mass_range" data="-0.03 0.03"/>
    <numeric name="inertia_range" data="-0.05 0.05"/>
    <numeric name="thrust_gain_range" data="-0.03 0.03"/>
    <numeric name="motor_tau_range" data="-0.1 0.1"/>
    <!-- settings whose best value differs from the rule that derives it (mjlearn.robots.settings;
      `mjlearn robots` lists every setting and its source). Measured on seeds 0-9 (docs/notebook/2026-12-14-tuning-seeds.md):
      - MPPI with 10 steps and sigma 2 mN for every planner (random samples around the nominal hover thrust
        rarely reach the steady offset that motors differing by a few percent need: oracle, seed 0, 2 s,
        39.9 cm with random, 4.6 cm with MPPI); the MPC flight's N 100, no terminal cost and no LQR guide
        (the settings measured, before those existed; the rules would give 583 samples over 12 steps).
      - no invariant inputs: its yaw drifts 0.5-0.9 rad while exploring, and a network without yaw cannot
        turn body velocities into x-y changes (MLP 0/5 -> 1/5, ensemble 0/5 -> 2/5, seeds 0-4).
      - 8 rounds of model-based RL for the networks: no planner setting, network size or input set lifts
        the MLP MPC above 3/10 seeds within 5 cm on the exploration data alone, its own flights do (rounds
        0, 1, 3, 5, 8: 3, 4, 7, 8, 10 of 10 within 5 cm); least squares does better without them. -->
    <text name="planner" data="mppi"/>
    <numeric name="planner_horizon" data="10"/>
    <numeric name="planner_sigma" data="0.002"/>
    <numeric name="mpc_samples" data="100"/>
    <numeric name="mpc_horizon" data="10"/>
    <numeric name="mpc_sigma" data="0.002"/>
    <numeric name="terminal_cost" data="0"/>
    <numeric name="lqr_guide" data="0"/>
    <numeric name="invariant_inputs" data="0"/>
    <numeric name="iterations_mlp" data="8"/>
    <numeric name="iterations_ensemble" data="8"/>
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
    <general name="thrust_1" site="rotor_1" gear="0 0 1 0 0 -0.0251" dyntype="filter" dynprm="0.069"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.149"/>
    <general name="thrust_2" site="rotor_2" gear="0 0 1 0 0 0.0251" dyntype="filter" dynprm="0.069"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.149"/>
    <general name="thrust_3" site="rotor_3" gear="0 0 1 0 0 -0.0251" dyntype="filter" dynprm="0.069"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.149"/>
    <general name="thrust_4" site="rotor_4" gear="0 0 1 0 0 0.0251" dyntype="filter" dynprm="0.069"
             gaintype="fixed" gainprm="1" biastype="none" ctrllimited="true" ctrlrange="0 0.149"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- ctrl = act = m g / 4 = 0.027 * 9.81 / 4 (motors at steady state); tests check it against the model. -->
    <key name="hover" qpos="0 0 1 1 0 0 0" ctrl="0.0662175 0.0662175 0.0662175 0.0662175" act="0.0662175 0.0662175 0.0662175 0.0662175"/>
  </keyframe>
</mujoco>
