<mujoco model="turtlebot3">
  <!--
  TurtleBot3-Burger-class differential drive for the kideepc_ros "mujoco" plant (written for
  this package; numbers from public specs, sources below). Units: m, kg, s, rad, N, N m.

  Layout: two driven wheels on one axle, a frictionless rear caster where the Burger has its
  ball caster and a second one at the front (not on the real robot, see "contact"). The free
  body's origin is the axle centre (the plant reads the pose and the forward speed there).

  chassis   0.940 kg = base 0.826 kg + LDS 0.114 kg, with the base link's inertia
            (off-diagonal terms dropped): 2.2124e-3, 2.1194e-3, 2.0064e-3 kg m^2; CoM above
            the axle as the base link's inertial origin (ROBOTIS-GIT/turtlebot3
            turtlebot3_description/urdf/turtlebot3_burger.urdf), 0.060 m above the floor
            (an estimate: battery and boards low in the layered chassis). Collision box
            0.140 x 0.140 x 0.143 m centred 0.032 m behind the axle (URDF).
  wheels    radius 0.033 m, track 0.160 m, 0.0285 kg, spin inertia 2.07e-5 kg m^2 (URDF);
            rear caster 0.081 m behind the axle (URDF). Total mass 0.997 kg.
  motors    NOT the real Burger's. Its Dynamixel XL430-W250 (1.4 N m stall) tops out at
            0.22 m/s, but the controller's reference needs up to about 1 m/s. These are the
            same motors geared to reach 1.2 m/s with the stall torque scaled down by the same
            ratio (constant power: weak motors): wheel speed 1.2 / 0.033 = 36.36 rad/s
            (ctrlrange), torque 1.4 * 0.22 / 1.2 = 0.2567 N m per wheel (forcerange).
  drive     velocity actuators, kv = 2.82e-3 N m s/rad (a chosen number): straight-line
            mechanical time constant J_eff / kv = (2.07e-5 + 0.997 / 2 * 0.033^2) / 2.82e-3
            = 0.20 s, the order of the paper's velocity lags.
  contact   wheels: spheres (steady single-point contacts), sliding friction 1.0, priority 1
            so their friction rules the wheel-floor contact (the slippery patch scales it).
            Casters: frictionless spheres, condim 1, priority 1 (a caster with friction
            drags), sprung: a soft contact (solref time constant 0.05 s, critically damped)
            so that the wheels keep about 70 % of the weight. The front caster holds the
            pitch: with the CoM over the axle, the robot would otherwise balance on it.
            Timestep 2 ms, implicitfast, elliptic cones.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="wheel">
      <joint type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.033" condim="3" priority="1" friction="1.0 0.005 0.0001"
            rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="caster">
      <geom type="sphere" size="0.008" condim="1" priority="1" friction="0 0 0" solref="0.05 1"
            rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" rgba="0.8 0.8 0.8 1"/>
    <light pos="0 0 3" dir="0 0 -1"/>
    <!-- origin at the axle centre, one wheel radius above the floor -->
    <body name="chassis" pos="0 0 0.033">
      <freejoint name="root"/>
      <inertial pos="0 0 0.027" mass="0.940" diaginertia="2.2124e-3 2.1194e-3 2.0064e-3"/>
      <geom name="chassis" type="box" pos="-0.032 0 0.047" size="0.070 0.070 0.0715"
            rgba="0.4 0.4 0.4 1"/>
      <!-- casters touching the floor: centre 0.033 - 0.008 below the axle -->
      <geom name="rear_caster" class="caster" pos="-0.081 0 -0.025"/>
      <geom name="front_caster" class="caster" pos="0.030 0 -0.025"/>
      <body name="left_wheel" pos="0 0.080 0">
        <joint name="left_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.0285" diaginertia="1.1176e-5 2.0713e-5 1.1192e-5"/>
        <geom name="left_wheel" class="wheel"/>
      </body>
      <body name="right_wheel" pos="0 -0.080 0">
        <joint name="right_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.0285" diaginertia="1.1176e-5 2.0713e-5 1.1192e-5"/>
        <geom name="right_wheel" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left" joint="left_wheel" kv="2.82e-3" ctrlrange="-36.36 36.36"
              forcerange="-0.2567 0.2567"/>
    <velocity name="right" joint="right_wheel" kv="2.82e-3" ctrlrange="-36.36 36.36"
              forcerange="-0.2567 0.2567"/>
  </actuator>
</mujoco>
