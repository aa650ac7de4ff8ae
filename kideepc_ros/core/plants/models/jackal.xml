<mujoco model="jackal">
  <!--
  Jackal-class differential drive for the kideepc_ros "mujoco" plant (written for this
  package; numbers from public specs, sources below). Units: m, kg, s, rad, N, N m.

  Layout: the real Jackal is a 4-wheel skid steer, whose instantaneous centre of rotation
  lies on the line between its axles. Its differential-drive equivalent here: one driven
  wheel per side (that side's two wheels lumped) on a virtual axle at the chassis centre,
  and a frictionless sprung caster at each real axle position (front and rear), so the
  kinematics is an exact differential drive with the geometric track. The free body's
  origin is the axle centre (the plant reads the pose and the forward speed there).

  chassis   16.523 kg, CoM 0.012 m ahead of the chassis centre and 0.067 m above the chassis
            origin, i.e. 0.0325 m above the axle (jackal/jackal
            jackal_description/urdf/jackal.urdf.xacro, chassis_link inertial; its 0.002 m
            lateral offset dropped); inertia of a uniform box of the chassis size
            0.420 x 0.310 x 0.184 m (same file): m/12 (b^2 + c^2) = 0.1786, 0.2895,
            0.3752 kg m^2. The chassis origin is 0.0345 m below the wheel axes (same file).
  wheels    radius 0.098 m, wheelbase 0.262 m (URDF), track 0.376 m (Clearpath spec sheet;
            the URDF has 0.37559); each driven wheel is one side's pair: 2 x 0.477 kg, spin
            inertia 2 x 0.0024 kg m^2 (URDF). Total mass 18.431 kg.
  limits    2.0 m/s (jackal_control/config/control.yaml): wheel speed 2.0 / 0.098 =
            20.41 rad/s (ctrlrange); an acceleration of 20 m/s^2 (same file) worth of torque
            for the whole robot: 20 * 18.431 * 0.098 / 2 = 18.06 N m per wheel (forcerange).
  drive     velocity actuators, kv = 0.467 N m s/rad (a chosen number, the real loop gains
            are not published): straight-line mechanical time constant J_eff / kv =
            (2 x 0.0024 + 18.431 / 2 * 0.098^2) / 0.467 = 0.20 s, the order of the paper's
            velocity lags.
  contact   wheels: spheres (steady single-point contacts), sliding friction 1.0 (rubber on
            a hard floor), priority 1 so their friction rules the wheel-floor contact (the
            slippery patch scales it). Casters: frictionless spheres, condim 1, priority 1
            (a caster with friction drags), sprung: a soft contact (solref time constant
            0.05 s, critically damped) so that the wheels keep about 70 % of the weight with
            a caster at each end. Timestep 2 ms, implicitfast, elliptic cones.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="wheel">
      <joint type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.098" condim="3" priority="1" friction="1.0 0.005 0.0001"
            rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="caster">
      <geom type="sphere" size="0.04" condim="1" priority="1" friction="0 0 0" solref="0.05 1"
            rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" rgba="0.8 0.8 0.8 1"/>
    <light pos="0 0 3" dir="0 0 -1"/>
    <!-- origin at the axle centre, one wheel radius above the floor -->
    <body name="chassis" pos="0 0 0.098">
      <freejoint name="root"/>
      <inertial pos="0.012 0 0.0325" mass="16.523" diaginertia="0.1786 0.2895 0.3752"/>
      <geom name="chassis" type="box" pos="0 0 0.0575" size="0.210 0.155 0.092"
            rgba="0.2 0.2 0.2 1"/>
      <!-- casters at the real axles, touching the floor: centre 0.098 - 0.04 below the axle -->
      <geom name="front_caster" class="caster" pos="0.131 0 -0.058"/>
      <geom name="rear_caster" class="caster" pos="-0.131 0 -0.058"/>
      <body name="left_wheel" pos="0 0.188 0">
        <joint name="left_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.954" diaginertia="0.0026 0.0048 0.0026"/>
        <geom name="left_wheel" class="wheel"/>
      </body>
      <body name="right_wheel" pos="0 -0.188 0">
        <joint name="right_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.954" diaginertia="0.0026 0.0048 0.0026"/>
        <geom name="right_wheel" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left" joint="left_wheel" kv="0.467" ctrlrange="-20.41 20.41"
              forcerange="-18.06 18.06"/>
    <velocity name="right" joint="right_wheel" kv="0.467" ctrlrange="-20.41 20.41"
              forcerange="-18.06 18.06"/>
  </actuator>
</mujoco>
