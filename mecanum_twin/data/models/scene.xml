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

  <sensor>
    <contact name="wheel1_roller0_contact" geom1="wheel1_roller0" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller1_contact" geom1="wheel1_roller1" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller2_contact" geom1="wheel1_roller2" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller3_contact" geom1="wheel1_roller3" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller4_contact" geom1="wheel1_roller4" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller5_contact" geom1="wheel1_roller5" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller6_contact" geom1="wheel1_roller6" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller7_contact" geom1="wheel1_roller7" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller8_contact" geom1="wheel1_roller8" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel1_roller9_contact" geom1="wheel1_roller9" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller0_contact" geom1="wheel2_roller0" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller1_contact" geom1="wheel2_roller1" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller2_contact" geom1="wheel2_roller2" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller3_contact" geom1="wheel2_roller3" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller4_contact" geom1="wheel2_roller4" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller5_contact" geom1="wheel2_roller5" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller6_contact" geom1="wheel2_roller6" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller7_contact" geom1="wheel2_roller7" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller8_contact" geom1="wheel2_roller8" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel2_roller9_contact" geom1="wheel2_roller9" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller0_contact" geom1="wheel3_roller0" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller1_contact" geom1="wheel3_roller1" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller2_contact" geom1="wheel3_roller2" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller3_contact" geom1="wheel3_roller3" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller4_contact" geom1="wheel3_roller4" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller5_contact" geom1="wheel3_roller5" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller6_contact" geom1="wheel3_roller6" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller7_contact" geom1="wheel3_roller7" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller8_contact" geom1="wheel3_roller8" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel3_roller9_contact" geom1="wheel3_roller9" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller0_contact" geom1="wheel4_roller0" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller1_contact" geom1="wheel4_roller1" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller2_contact" geom1="wheel4_roller2" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller3_contact" geom1="wheel4_roller3" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller4_contact" geom1="wheel4_roller4" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller5_contact" geom1="wheel4_roller5" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller6_contact" geom1="wheel4_roller6" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller7_contact" geom1="wheel4_roller7" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller8_contact" geom1="wheel4_roller8" geom2="floor" num="1" data="found force pos"/>
    <contact name="wheel4_roller9_contact" geom1="wheel4_roller9" geom2="floor" num="1" data="found force pos"/>
  </sensor>
</mujoco>
