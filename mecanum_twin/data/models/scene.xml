<mujoco model="mecanum_scene">
  <include file="mecanum.xml"/>
  <compiler angle="radian"/>

  <asset>
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="10 10 0.1" type="plane" contype="0" conaffinity="2" friction="1 0 0" solref="0.004" solimp="0.95 0.99" material="grid"/>
    <light name="sun" pos="0 0 5" type="directional"/>
  </worldbody>
</mujoco>
