<!-- MuJoCo Menagerie bitcraze_crazyflie_2/cf2.xml (google-deepmind/mujoco_menagerie, MIT, Copyright
  2024 varadVaidya), changed for mjlearn's tests: its visual and collision mesh geoms and their mesh
  assets are removed, so the file needs no asset files. The inertia is explicit (inertiafromgeom false),
  so mass and inertia are the original's; without its collision meshes it does not touch the ground,
  which a flight never does. Everything else is as Menagerie ships it: one site driven by a body
  thrust and three moments. -->
<mujoco model="cf2">
  <option integrator="RK4" density="1.225" viscosity="1.8e-5"/>

  <compiler inertiafromgeom="false" meshdir="assets" autolimits="true"/>

  <default>
    <default class="cf2">
      <default class="visual">
        <geom group="2" type="mesh" contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom group="3" type="mesh"/>
      </default>
      <site group="5"/>
    </default>
  </default>

  <worldbody>
    <body name="cf2" pos="0 0 0.1" childclass="cf2">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>
      <camera name="track" pos="-1 0 .5" xyaxes="0 -1 0 1 0 2" mode="trackcom"/>
      <site name="imu"/>
      <site name="actuation"/>
    </body>
  </worldbody>

  <actuator>
    <motor class="cf2" ctrlrange="0 0.35" gear="0 0 1 0 0 0" site="actuation" name="body_thrust"/>
    <motor class="cf2" ctrlrange="-1 1" gear="0 0 0 -0.00001 0 0" site="actuation" name="x_moment"/>
    <motor class="cf2" ctrlrange="-1 1" gear="0 0 0 0 -0.00001 0" site="actuation" name="y_moment"/>
    <motor class="cf2" ctrlrange="-1 1" gear="0 0 0 0 0 -0.00001" site="actuation" name="z_moment"/>
  </actuator>

  <sensor>
    <gyro name="body_gyro" site="imu"/>
    <accelerometer name="body_linacc" site="imu"/>
    <framequat name="body_quat" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <key name="hover" qpos="0 0 0.1 1 0 0 0" ctrl="0.26487 0 0 0"/>
  </keyframe>
</mujoco>
