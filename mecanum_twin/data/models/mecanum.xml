<mujoco model="mecanum">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.001" impratio="100" tolerance="1e-10" integrator="discrete" cone="elliptic" jacobian="sparse" solver="PGS" iterations="20">
    <flag diagexact="enable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="roller">
      <joint axis="1 0 0"/>
      <geom size="0.0409235 0.02 0.02" type="ellipsoid" contype="2" friction="1 0 0" solref="0.004" solimp="0.95 0.99" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis" pos="0 0 0.05">
      <inertial pos="0 0 0" mass="7" diaginertia="0.287292 0.114392 0.398767"/>
      <joint name="root" type="free"/>
      <geom name="deck" size="0.25 0.305 0.015" type="box" rgba="0.3 0.45 0.7 1"/>
      <body name="payload">
        <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
        <geom name="payload_plate" size="0.176 0.21 0.0025" pos="0 0 0.0175" type="box" group="2" rgba="0.8 0.6 0.2 0.4"/>
      </body>
      <body name="wheel1" pos="0.22 0.35 0">
        <inertial pos="0 0 0" mass="0.36" diaginertia="0.000436966 0.00045253 0.000436966"/>
        <joint name="wheel1" armature="0.00233472" damping="2.56791" axis="0 1 0"/>
        <geom name="hub1" size="0.0149941 0.015" quat="0.707107 0.707107 0 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
        <body name="wheel1_roller0" pos="0 0 -0.0299881" quat="0.92388 0 0 -0.382683">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller0" class="roller"/>
          <geom name="wheel1_roller0" class="roller"/>
        </body>
        <body name="wheel1_roller1" pos="-0.0176266 0 -0.0242609" quat="0.878662 -0.118256 0.285494 -0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller1" class="roller"/>
          <geom name="wheel1_roller1" class="roller"/>
        </body>
        <body name="wheel1_roller2" pos="-0.0285204 0 -0.00926683" quat="0.747434 -0.224936 0.543043 -0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller2" class="roller"/>
          <geom name="wheel1_roller2" class="roller"/>
        </body>
        <body name="wheel1_roller3" pos="-0.0285204 0 0.00926683" quat="0.543043 -0.309597 0.747434 -0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller3" class="roller"/>
          <geom name="wheel1_roller3" class="roller"/>
        </body>
        <body name="wheel1_roller4" pos="-0.0176266 0 0.0242609" quat="0.285494 -0.363954 0.878662 -0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller4" class="roller"/>
          <geom name="wheel1_roller4" class="roller"/>
        </body>
        <body name="wheel1_roller5" pos="0 0 0.0299881" quat="0 -0.382683 0.92388 0">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller5" class="roller"/>
          <geom name="wheel1_roller5" class="roller"/>
        </body>
        <body name="wheel1_roller6" pos="0.0176266 0 0.0242609" quat="-0.285494 -0.363954 0.878662 0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller6" class="roller"/>
          <geom name="wheel1_roller6" class="roller"/>
        </body>
        <body name="wheel1_roller7" pos="0.0285204 0 0.00926683" quat="0.543043 0.309597 -0.747434 -0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller7" class="roller"/>
          <geom name="wheel1_roller7" class="roller"/>
        </body>
        <body name="wheel1_roller8" pos="0.0285204 0 -0.00926683" quat="0.747434 0.224936 -0.543043 -0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller8" class="roller"/>
          <geom name="wheel1_roller8" class="roller"/>
        </body>
        <body name="wheel1_roller9" pos="0.0176266 0 -0.0242609" quat="0.878662 0.118256 -0.285494 -0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel1_roller9" class="roller"/>
          <geom name="wheel1_roller9" class="roller"/>
        </body>
      </body>
      <body name="wheel2" pos="0.22 -0.35 0">
        <inertial pos="0 0 0" mass="0.36" diaginertia="0.000436966 0.00045253 0.000436966"/>
        <joint name="wheel2" armature="0.00233472" damping="2.56791" axis="0 1 0"/>
        <geom name="hub2" size="0.0149941 0.015" quat="0.707107 0.707107 0 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
        <body name="wheel2_roller0" pos="0 0 -0.0299881" quat="0.92388 0 0 0.382683">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller0" class="roller"/>
          <geom name="wheel2_roller0" class="roller"/>
        </body>
        <body name="wheel2_roller1" pos="-0.0176266 0 -0.0242609" quat="0.878662 0.118256 0.285494 0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller1" class="roller"/>
          <geom name="wheel2_roller1" class="roller"/>
        </body>
        <body name="wheel2_roller2" pos="-0.0285204 0 -0.00926683" quat="0.747434 0.224936 0.543043 0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller2" class="roller"/>
          <geom name="wheel2_roller2" class="roller"/>
        </body>
        <body name="wheel2_roller3" pos="-0.0285204 0 0.00926683" quat="0.543043 0.309597 0.747434 0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller3" class="roller"/>
          <geom name="wheel2_roller3" class="roller"/>
        </body>
        <body name="wheel2_roller4" pos="-0.0176266 0 0.0242609" quat="0.285494 0.363954 0.878662 0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller4" class="roller"/>
          <geom name="wheel2_roller4" class="roller"/>
        </body>
        <body name="wheel2_roller5" pos="0 0 0.0299881" quat="0 0.382683 0.92388 0">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller5" class="roller"/>
          <geom name="wheel2_roller5" class="roller"/>
        </body>
        <body name="wheel2_roller6" pos="0.0176266 0 0.0242609" quat="-0.285494 0.363954 0.878662 -0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller6" class="roller"/>
          <geom name="wheel2_roller6" class="roller"/>
        </body>
        <body name="wheel2_roller7" pos="0.0285204 0 0.00926683" quat="0.543043 -0.309597 -0.747434 0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller7" class="roller"/>
          <geom name="wheel2_roller7" class="roller"/>
        </body>
        <body name="wheel2_roller8" pos="0.0285204 0 -0.00926683" quat="0.747434 -0.224936 -0.543043 0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller8" class="roller"/>
          <geom name="wheel2_roller8" class="roller"/>
        </body>
        <body name="wheel2_roller9" pos="0.0176266 0 -0.0242609" quat="0.878662 -0.118256 -0.285494 0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel2_roller9" class="roller"/>
          <geom name="wheel2_roller9" class="roller"/>
        </body>
      </body>
      <body name="wheel3" pos="-0.22 -0.35 0">
        <inertial pos="0 0 0" mass="0.36" diaginertia="0.000436966 0.00045253 0.000436966"/>
        <joint name="wheel3" armature="0.00233472" damping="2.56791" axis="0 1 0"/>
        <geom name="hub3" size="0.0149941 0.015" quat="0.707107 0.707107 0 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
        <body name="wheel3_roller0" pos="0 0 -0.0299881" quat="0.92388 0 0 -0.382683">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller0" class="roller"/>
          <geom name="wheel3_roller0" class="roller"/>
        </body>
        <body name="wheel3_roller1" pos="-0.0176266 0 -0.0242609" quat="0.878662 -0.118256 0.285494 -0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller1" class="roller"/>
          <geom name="wheel3_roller1" class="roller"/>
        </body>
        <body name="wheel3_roller2" pos="-0.0285204 0 -0.00926683" quat="0.747434 -0.224936 0.543043 -0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller2" class="roller"/>
          <geom name="wheel3_roller2" class="roller"/>
        </body>
        <body name="wheel3_roller3" pos="-0.0285204 0 0.00926683" quat="0.543043 -0.309597 0.747434 -0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller3" class="roller"/>
          <geom name="wheel3_roller3" class="roller"/>
        </body>
        <body name="wheel3_roller4" pos="-0.0176266 0 0.0242609" quat="0.285494 -0.363954 0.878662 -0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller4" class="roller"/>
          <geom name="wheel3_roller4" class="roller"/>
        </body>
        <body name="wheel3_roller5" pos="0 0 0.0299881" quat="0 -0.382683 0.92388 0">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller5" class="roller"/>
          <geom name="wheel3_roller5" class="roller"/>
        </body>
        <body name="wheel3_roller6" pos="0.0176266 0 0.0242609" quat="-0.285494 -0.363954 0.878662 0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller6" class="roller"/>
          <geom name="wheel3_roller6" class="roller"/>
        </body>
        <body name="wheel3_roller7" pos="0.0285204 0 0.00926683" quat="0.543043 0.309597 -0.747434 -0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller7" class="roller"/>
          <geom name="wheel3_roller7" class="roller"/>
        </body>
        <body name="wheel3_roller8" pos="0.0285204 0 -0.00926683" quat="0.747434 0.224936 -0.543043 -0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller8" class="roller"/>
          <geom name="wheel3_roller8" class="roller"/>
        </body>
        <body name="wheel3_roller9" pos="0.0176266 0 -0.0242609" quat="0.878662 0.118256 -0.285494 -0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel3_roller9" class="roller"/>
          <geom name="wheel3_roller9" class="roller"/>
        </body>
      </body>
      <body name="wheel4" pos="-0.22 0.35 0">
        <inertial pos="0 0 0" mass="0.36" diaginertia="0.000436966 0.00045253 0.000436966"/>
        <joint name="wheel4" armature="0.00233472" damping="2.56791" axis="0 1 0"/>
        <geom name="hub4" size="0.0149941 0.015" quat="0.707107 0.707107 0 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
        <body name="wheel4_roller0" pos="0 0 -0.0299881" quat="0.92388 0 0 0.382683">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller0" class="roller"/>
          <geom name="wheel4_roller0" class="roller"/>
        </body>
        <body name="wheel4_roller1" pos="-0.0176266 0 -0.0242609" quat="0.878662 0.118256 0.285494 0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller1" class="roller"/>
          <geom name="wheel4_roller1" class="roller"/>
        </body>
        <body name="wheel4_roller2" pos="-0.0285204 0 -0.00926683" quat="0.747434 0.224936 0.543043 0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller2" class="roller"/>
          <geom name="wheel4_roller2" class="roller"/>
        </body>
        <body name="wheel4_roller3" pos="-0.0285204 0 0.00926683" quat="0.543043 0.309597 0.747434 0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller3" class="roller"/>
          <geom name="wheel4_roller3" class="roller"/>
        </body>
        <body name="wheel4_roller4" pos="-0.0176266 0 0.0242609" quat="0.285494 0.363954 0.878662 0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller4" class="roller"/>
          <geom name="wheel4_roller4" class="roller"/>
        </body>
        <body name="wheel4_roller5" pos="0 0 0.0299881" quat="0 0.382683 0.92388 0">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller5" class="roller"/>
          <geom name="wheel4_roller5" class="roller"/>
        </body>
        <body name="wheel4_roller6" pos="0.0176266 0 0.0242609" quat="-0.285494 0.363954 0.878662 -0.118256">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller6" class="roller"/>
          <geom name="wheel4_roller6" class="roller"/>
        </body>
        <body name="wheel4_roller7" pos="0.0285204 0 0.00926683" quat="0.543043 -0.309597 -0.747434 0.224936">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller7" class="roller"/>
          <geom name="wheel4_roller7" class="roller"/>
        </body>
        <body name="wheel4_roller8" pos="0.0285204 0 -0.00926683" quat="0.747434 -0.224936 -0.543043 0.309597">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller8" class="roller"/>
          <geom name="wheel4_roller8" class="roller"/>
        </body>
        <body name="wheel4_roller9" pos="0.0176266 0 -0.0242609" quat="0.878662 -0.118256 -0.285494 0.363954">
          <inertial pos="0 0 0" mass="0.004" diaginertia="6.4e-07 1.65979e-06 1.65979e-06"/>
          <joint name="wheel4_roller9" class="roller"/>
          <geom name="wheel4_roller9" class="roller"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="motor1" joint="wheel1" gear="64" biastype="affine" gainprm="0.00684211" biasprm="0 0 -0.000464069"/>
    <general name="motor2" joint="wheel2" gear="64" biastype="affine" gainprm="0.00684211" biasprm="0 0 -0.000464069"/>
    <general name="motor3" joint="wheel3" gear="64" biastype="affine" gainprm="0.00684211" biasprm="0 0 -0.000464069"/>
    <general name="motor4" joint="wheel4" gear="64" biastype="affine" gainprm="0.00684211" biasprm="0 0 -0.000464069"/>
  </actuator>
</mujoco>
