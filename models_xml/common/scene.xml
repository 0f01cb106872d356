<!-- Scene parts shared by every robot: headless-friendly visual quality, sky and floor textures, light.
     shadowsize="0" offsamples="0": MuJoCo's default 4096 shadow map and 4x MSAA render ~14 frames/s on
     software GL (llvmpipe) at 320x240; without them ~500 frames/s. Coarser tessellation (16 slices,
     4 stacks, 1 quad) cuts the Crazyflie's CPU time per frame by a third and looks the same at 320x240.
     Each robot defines its own "floor" material (texrepeat sets the checker size to suit the robot's
     scale) and puts its sites in group 4, which MuJoCo does not draw by default. -->
<mujoco>
  <visual>
    <quality shadowsize="0" offsamples="0" numslices="16" numstacks="4" numquads="1"/>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.62 0.82" rgb2="0.05 0.08 0.12" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.26 0.30" rgb2="0.30 0.34 0.38" width="256" height="256" mark="edge" markrgb="0.6 0.6 0.6"/>
    <!-- A light frame against the dark floor; front (+x) red, back (-x) blue, slightly see-through. -->
    <material name="frame" rgba="0.85 0.85 0.88 1"/>
    <material name="board" rgba="0.10 0.45 0.25 1"/>
    <material name="front" rgba="0.90 0.20 0.15 0.8"/>
    <material name="back" rgba="0.20 0.45 0.95 0.8"/>
  </asset>
</mujoco>
