<!-- MuJoCo Menagerie bitcraze_crazyflie_2/cf2.xml as first released (2024-03-03;
  google-deepmind/mujoco_menagerie, MIT, Copyright 2024 varadVaidya): no IMU site, no sensors, no
  camera. Changed for mjlearn's tests as cf2.xml is: the mesh geoms and mesh assets are removed (the
  inertia is explicit, so mass and inertia are the original's). -->
<mujoco model="cf2">
  <option integrator="RK4" density="1.225" viscosity="1.8e-5"/>

  <compiler inertiafromgeom="false" meshdir="cf2" autolimits="true"/>

  <default>
    <default class="visual">
      <geom group="2" type="mesh" contype="0" conaffinity="0"/>
    </default>
    <default class="collision">
      <geom group="3" type="mesh"/>
    </default>
  </default>

  <asset>
    <material name="polished_plastic" specular="0.5" shininess="0.225" rgba="0.631 0.659 0.678 1.0"/>
    <material name="polished_gold" specular="0.5" shininess="0.225" rgba="0.969 0.878 0.6 1.0"/>
    <material name="medium_gloss_plastic" specular="0.5" shininess="0.225" rgba="0.109 0.184 0.0 1.0"/>
    <material name="propeller_plastic" specular="0.5" shininess="0.225" rgba="0.792 0.820 0.933 1.0"/>
    <material name="polypropylene" specular="0.5" shininess="0.225" rgba="1.0 1.0 1.0 1.0"/>
    <material name="body_frame_plastic" specular="0.5" shininess="0.225" rgba="0.102 0.102 0.102 1.0"/>
    <material name="burnished_chrome" specular="0.5" shininess="0.225" rgba="0.898 0.898 0.898 1.0"/>
  </asset>

  <worldbody>
    <body name="cf2" pos="0 0 0.1">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>

      <site name="actuation" type="sphere" size="0.001 0.001 0.001" rgba="1 0 0 1" pos="0 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor ctrlrange="0 0.35" gear="0 0 1 0 0 0" site="actuation" name="body_thrust"/>
    <motor ctrllimited="true" ctrlrange="-0.00001 0.00001" gear="0 0 0 -1 0 0" site="actuation" name="x_moment"/>
    <motor ctrllimited="true" ctrlrange="-0.00001 0.00001" gear="0 0 0 0 -1 0" site="actuation" name="y_moment"/>
    <motor ctrlrange="-0.00001 0.00001" gear="0 0 0 0 0 -1" site="actuation" name="z_moment"/>
  </actuator>

  <keyframe>
    <key name="hover" qpos="0 0 0.3 1 0 0 0" ctrl="0.26487 0.0 0.0 0.0"/>
  </keyframe>
</mujoco>
