"""A physics-simulated differential-drive robot (MuJoCo) as a plant.

The robot is an MJCF model shipped with the package (``models/<name>.xml``): a free chassis
whose origin is the axle centre, two hinge wheels driven by MuJoCo ``velocity`` actuators
(torque ``kv (target - wheel speed)``, clamped to ``forcerange``) and frictionless casters.
Nothing is compensated: the controller is to learn whatever dynamics result (wheel and
chassis inertia, the torque limits, contact slip, the caster).

Commands. ``u = (u_v, u_omega)`` are the controller's commands in the paper's normalised
units, where the steady state is ``v = u_v`` m/s and ``omega = u_omega`` rad/s. They become
wheel-speed targets (rad/s) ``w_L = (u_v - u_omega b / 2) / r``, ``w_R = (u_v + u_omega b /
2) / r`` (``r`` wheel radius, ``b`` track, both read from the model), clipped to the robot's
wheel-speed limit (the actuators' ``ctrlrange``).

Robots (numbers and sources also in each XML file's comment):

``jackal``
    Jackal-class: chassis 16.523 kg with the URDF's centre of mass (0.012 m ahead of the
    chassis centre, 0.0325 m above the wheel axes) and the inertia of a uniform
    0.420 x 0.310 x 0.184 m box (0.179, 0.290, 0.375 kg m^2); wheel radius 0.098 m, track
    0.376 m, wheelbase 0.262 m (jackal/jackal ``jackal_description/urdf/jackal.urdf.xacro``;
    Clearpath spec sheet). The real robot is a 4-wheel skid steer, whose instantaneous
    centre of rotation lies between its axles; its differential-drive equivalent here has
    one driven wheel per side (that side's pair lumped: 2 x 0.477 kg) on a virtual axle at
    the chassis centre and a frictionless caster at each real axle position. Total mass
    18.43 kg. Wheel speed limit 2.0 m/s / r = 20.41 rad/s (``jackal_control/config/
    control.yaml``: 2.0 m/s); torque limit 18.06 N m per wheel, an acceleration of
    20 m/s^2 (same file) for the whole robot.
``turtlebot3``
    TurtleBot3-Burger-class: chassis 0.940 kg (base 0.826 kg + LDS 0.114 kg) with the base
    link's inertia (2.2e-3, 2.1e-3, 2.0e-3 kg m^2) and its centre of mass over the axle (the
    base link's inertial origin), 0.06 m above the floor (an estimate); wheels 0.0285 kg,
    radius 0.033 m, track 0.160 m, rear caster 0.081 m behind the axle
    (ROBOTIS-GIT/turtlebot3 ``turtlebot3_description/urdf/turtlebot3_burger.urdf``); total
    0.997 kg. A second caster at the front (not on the real robot) holds the pitch.
    **Weak motors, not the real ones:** the real Burger's Dynamixel XL430-W250 (1.4 N m
    stall) tops out at 0.22 m/s, but the controller's reference needs up to about 1 m/s.
    This model is the same robot with its motors geared to reach 1.2 m/s and the stall
    torque scaled down by the same ratio (constant power): wheel speed limit 1.2 / 0.033 =
    36.36 rad/s, torque limit 1.4 * 0.22 / 1.2 = 0.257 N m per wheel.

Both: actuator gain ``kv`` chosen (the real bases' loop gains are not published) so that the
straight-line mechanical time constant ``J_eff / kv`` is 0.2 s, ``J_eff = J_wheel + m r^2 /
2``, the order of the paper's velocity lags; the turning time constant follows from the yaw
inertia. The velocity actuator is a proportional loop: a steady load (e.g. a centre of mass
off the axle in a turn) leaves a speed error, which is why both centres of mass sit close to
the axle. Wheel-floor sliding friction 1.0 (sphere wheels: steady single contacts; the soft
contact's penetration makes the rolling radius about 0.5 % (turtlebot3) / 0.2 % (jackal)
smaller); the casters are frictionless (``condim="1" priority="1"``, a caster with friction
drags) and sprung (a soft contact, so the wheels keep about 70 % of the weight with a caster
at each end); time step ``SimSettings.mujoco_timestep`` (default 2 ms), ``implicitfast``,
elliptic friction cones.

Wheel servos (``mujoco_wheel_servo``): ``velocity``, the packaged proportional servo above
(a first-order lag), or ``pi``, an integrating servo whose speed answers as a second-order
loop with the natural frequency and damping of ``mujoco_wheel_loop`` (:func:`build_model`),
as a real base's PI speed loop does.

Disturbances, all in plant time (the physics clock, whole physics steps since the start):
``push`` (a world-frame force on the chassis's centre of mass through ``xfrc_applied``),
``slippery_patch`` (the wheels' sliding friction scaled while the axle centre is inside a
rectangle) and ``weak_motor`` (the left wheel's torque limit scaled from a time on). The
model has no rolling resistance or drivetrain friction, so steady driving on the flat takes
almost no torque: a weak motor shows only where the demand exceeds its reduced limit
(accelerating, braking, a push). A 0.5 m/s step asks about 13 % (jackal) / 17 %
(turtlebot3) of the full limit at first, so factors below that bite.
"""

from __future__ import annotations

import math
from importlib import resources

import mujoco
import numpy as np

from ..config import SimSettings
from .base import Plant

ROBOTS = ("turtlebot3", "jackal")
"""The packaged models, ``models/<name>.xml``."""

_CHUNK_SECONDS = 0.05
"""Longest physics span between two heading reads (s): the heading is unwrapped from its
change between reads, which must stay below pi (|omega| < 60 rad/s)."""

_SETTLE_SECONDS = 0.5
"""Physics time the model rests on its wheels before the start (s), so the run begins at the
contacts' equilibrium instead of with a drop of the soft contacts' penetration."""

_EPS = 1e-9
"""Tolerance (in physics steps) of the step counts: 1.0 s / 2 ms is 500 steps, not 499."""


def model_xml(robot: str) -> str:
    """The MJCF text of a packaged robot.

    Parameters
    ----------
    robot : str
        One of :data:`ROBOTS`.

    Returns
    -------
    str
        The model's XML.

    Raises
    ------
    ValueError
        ``robot`` is not a packaged model.
    """
    if robot not in ROBOTS:
        raise ValueError(f"unknown mujoco_robot {robot!r} (one of {', '.join(ROBOTS)})")
    return resources.files(__package__).joinpath("models", f"{robot}.xml").read_text()


def straight_line_inertia(model: mujoco.MjModel) -> float:
    """The inertia one wheel's servo drives when the robot runs straight (kg m^2).

    ``J_eff = J_wheel + m r^2 / 2``: the left wheel's inertia about its axle plus its
    half of the robot's mass ``m`` at the wheel radius ``r`` (the packaged servos' gains
    are set from it, see the module).
    """
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "left_wheel")
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "left_wheel")
    frame = np.empty(9)
    mujoco.mju_quat2Mat(frame, model.body_iquat[wheel])
    axis = frame.reshape(3, 3).T @ model.jnt_axis[joint]  # the axle in the principal frame
    wheel_inertia = float(np.sum(model.body_inertia[wheel] * axis * axis))
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "left_wheel")
    radius = float(model.geom_size[geom, 0])
    return wheel_inertia + 0.5 * float(model.body_subtreemass[chassis]) * radius * radius


def build_model(settings: SimSettings) -> mujoco.MjModel:
    """The packaged robot's model with the settings' physics time step and wheel servo.

    ``mujoco_wheel_servo: pi`` turns each wheel's ``velocity`` actuator into an
    ``intvelocity`` one (MjSpec ``set_to_intvelocity``): the activation integrates the
    speed target into an angle target, and the torque ``kp (angle target - angle) - kd
    speed`` (clamped to the same ``forcerange``) gives the speed the response
    ``omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2)`` on the straight-line inertia
    ``J``, with ``kp = J omega_n^2`` and ``kd = 2 zeta omega_n J`` (``mujoco_wheel_loop``).
    That is the shape of a real base's PI speed loop, which leaves no steady speed error.
    The integrator is not limited, since a wheel turns without end, so it winds up while
    the torque saturates.
    """
    spec = mujoco.MjSpec.from_string(model_xml(settings.mujoco_robot))
    if settings.mujoco_wheel_servo == "pi":
        inertia = straight_line_inertia(spec.compile())
        frequency, damping = (float(x) for x in settings.mujoco_wheel_loop)
        for actuator in spec.actuators:
            actuator.set_to_intvelocity(kp=inertia * frequency * frequency,
                                        kv=2.0 * damping * frequency * inertia)
    model = spec.compile()
    model.opt.timestep = settings.mujoco_timestep
    return model


class MujocoPlant(Plant):
    """A MuJoCo differential-drive robot with state ``[p_x, p_y, theta, v, omega]``.

    ``p_x, p_y`` (m) is the axle centre, ``theta`` (rad) the heading, unwrapped (continuous
    over turns), ``v`` (m/s) the body-frame forward velocity of the axle centre and ``omega``
    (rad/s) the yaw rate. The model and its data are built once; a step sets the wheel
    targets and runs whole physics steps, carrying the remainder of a span to the next call
    so that no time is lost over many calls.

    Parameters
    ----------
    settings : SimSettings
        ``sample_time`` (s), ``initial_pose`` (m, m, rad), ``u_min``/``u_max``,
        ``mujoco_robot``, ``mujoco_timestep`` (s), ``mujoco_wheel_servo``,
        ``mujoco_wheel_loop``, ``push``, ``slippery_patch`` and ``weak_motor`` (see
        :class:`~kideepc_ros.core.config.SimSettings`).
    """

    def __init__(self, settings: SimSettings) -> None:
        super().__init__(settings)
        model = build_model(settings)
        self.model = model
        """The MuJoCo model (its friction and force limits change under the disturbances)."""
        self.data = mujoco.MjData(model)
        """The MuJoCo data (the physics state)."""
        self.dt = float(model.opt.timestep)
        """Physics time step (s)."""

        def geom(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

        def body(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

        self._chassis = body("chassis")
        self._wheel_geoms = np.array([geom("left_wheel"), geom("right_wheel")])
        self.wheel_radius = float(model.geom_size[self._wheel_geoms[0], 0])
        """Wheel radius r (m), from the model."""
        self.track = float(model.body_pos[body("left_wheel"), 1]
                           - model.body_pos[body("right_wheel"), 1])
        """Track b (m): distance between the wheel contacts, from the model."""
        self.mass = float(model.body_subtreemass[self._chassis])
        """Total mass (kg)."""
        self._left = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "left")
        self._wheel_limit = float(np.min(np.abs(model.actuator_ctrlrange)))
        self.wheel_speed_limit = self._wheel_limit
        """Largest wheel-speed target (rad/s): the actuators' ``ctrlrange``."""
        self._friction = model.geom_friction[self._wheel_geoms, 0].copy()
        self._left_force = model.actuator_forcerange[self._left].copy()

        self._settle(settings.initial_pose)
        self._k = 0
        """Physics steps taken since the start."""
        self._target = 0.0
        """Plant time requested so far (s); the steps taken trail it by less than ``dt``."""
        self._turns = 0
        self._yaw0 = self._last_yaw = self._yaw()
        self._theta0 = float(settings.initial_pose[2])

        push_start, push_duration, fx, fy = (float(x) for x in settings.push)
        self._push_force = np.array([fx, fy, 0.0])
        self._push = (self._step_index(push_start), self._step_index(push_start + push_duration))
        if push_duration <= 0.0 or not (fx or fy):
            self._push = (0, 0)
        weak_time, weak_factor = (float(x) for x in settings.weak_motor)
        if weak_factor < 0.0:
            raise ValueError(f"weak_motor factor must be >= 0 (got {weak_factor})")
        self._weak_factor = weak_factor
        self._weak_from = self._step_index(weak_time) if weak_factor != 1.0 else None
        x_min, y_min, x_max, y_max, scale = (float(x) for x in settings.slippery_patch)
        if scale < 0.0:
            raise ValueError(f"slippery_patch friction scale must be >= 0 (got {scale})")
        self._patch = ((x_min, y_min, x_max, y_max, scale)
                       if x_max > x_min and y_max > y_min and scale != 1.0 else None)
        self._events = sorted({k for k in (*self._push, self._weak_from)
                               if k is not None and k > 0})
        self._pushing = self._weak = self._slippery = False
        self._chunk = max(1, int(_CHUNK_SECONDS / self.dt + _EPS))

    # -- the plant interface --------------------------------------------------------------

    def _step(self, u: np.ndarray) -> None:
        """Advance one Ts (``settings.sample_time``, s) with the clipped ``u`` (2,) held."""
        self._advance(self.settings.sample_time, u)

    def _advance(self, seconds: float, u: np.ndarray) -> None:
        """Advance ``seconds`` (> 0, s) with the clipped ``u`` (2,) held.

        Runs the whole physics steps that fit into the plant time requested so far; the
        remainder (< ``dt``) is carried to the next call, so the physics clock never trails
        :attr:`Plant.time` by a step or more however the time is cut up.
        """
        self._target += seconds
        steps = math.floor(self._target / self.dt + _EPS) - self._k
        self.data.ctrl[:] = self._targets(float(u[0]), float(u[1]))
        if steps > 0:
            self._run(steps)

    def wheel_targets(self, u: np.ndarray) -> np.ndarray:
        """Wheel-speed targets of a command, clipped to the robot's limit.

        Parameters
        ----------
        u : numpy.ndarray
            ``(u_v, u_omega)``, shape (2,): m/s and rad/s in steady state.

        Returns
        -------
        numpy.ndarray
            ``(w_L, w_R)`` (rad/s), shape (2,).
        """
        return np.array(self._targets(float(u[0]), float(u[1])))

    def _targets(self, u_v: float, u_w: float) -> tuple[float, float]:
        half = 0.5 * u_w * self.track
        limit = self._wheel_limit
        left = min(max((u_v - half) / self.wheel_radius, -limit), limit)
        right = min(max((u_v + half) / self.wheel_radius, -limit), limit)
        return left, right

    @property
    def physics_time(self) -> float:
        """Physics time (s): whole physics steps since the start times ``dt``."""
        return self._k * self.dt

    @property
    def chassis_height(self) -> float:
        """Height of the axle centre above the floor (m): one wheel radius on the ground."""
        return float(self.data.qpos[2])

    # -- internals ------------------------------------------------------------------------

    def _step_index(self, seconds: float) -> int:
        """The first physics step that starts at or after ``seconds`` (s)."""
        return max(0, math.ceil(seconds / self.dt - _EPS))

    def _settle(self, pose: list[float]) -> None:
        """Let the robot come to rest on its wheels, then put it at ``pose`` (m, m, rad)."""
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        mujoco.mj_step(model, data, max(1, round(_SETTLE_SECONDS / self.dt)))
        half = 0.5 * float(pose[2])
        # The settled attitude (a pitch onto the caster) turned by the initial heading.
        rest = data.qpos[3:7].copy()
        turned = np.empty(4)
        mujoco.mju_mulQuat(turned, np.array([math.cos(half), 0.0, 0.0, math.sin(half)]), rest)
        data.qpos[0:2] = pose[0], pose[1]
        data.qpos[3:7] = turned
        data.qvel[:] = 0.0
        data.qacc_warmstart[:] = 0.0
        data.ctrl[:] = 0.0
        data.time = 0.0
        mujoco.mj_forward(model, data)

    def _yaw(self) -> float:
        w, x, y, z = self.data.qpos[3:7].tolist()
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def _read_heading(self) -> None:
        yaw = self._yaw()
        change = yaw - self._last_yaw
        if change > math.pi:
            self._turns -= 1
        elif change < -math.pi:
            self._turns += 1
        self._last_yaw = yaw

    def _apply_events(self, k: int) -> None:
        """Set the time-triggered disturbances for physics step ``k``."""
        pushing = self._push[0] <= k < self._push[1]
        if pushing != self._pushing:
            self.data.xfrc_applied[self._chassis, 0:3] = self._push_force if pushing else 0.0
            self._pushing = pushing
        weak = self._weak_from is not None and k >= self._weak_from
        if weak != self._weak:
            factor = self._weak_factor if weak else 1.0
            self.model.actuator_forcerange[self._left] = self._left_force * factor
            self._weak = weak

    def _apply_patch(self) -> None:
        """Scale the wheels' sliding friction while the axle centre is in the patch."""
        x_min, y_min, x_max, y_max, scale = self._patch  # type: ignore[misc]
        x, y = self.data.qpos[0:2].tolist()
        slippery = x_min <= x <= x_max and y_min <= y <= y_max
        if slippery != self._slippery:
            self.model.geom_friction[self._wheel_geoms, 0] = (
                self._friction * scale if slippery else self._friction)
            self._slippery = slippery

    def _run(self, steps: int) -> None:
        """Take ``steps`` physics steps with the current wheel targets; update the state."""
        model, data = self.model, self.data
        k, end = self._k, self._k + steps
        while k < end:
            self._apply_events(k)
            stop = min(end, k + self._chunk)
            for event in self._events:
                if k < event < stop:
                    stop = event
                    break
            if self._patch is None:
                mujoco.mj_step(model, data, stop - k)
            else:
                for _ in range(stop - k):
                    self._apply_patch()
                    mujoco.mj_step(model, data)
            k = stop
            self._read_heading()
        self._k = k
        self._update_state()

    def _update_state(self) -> None:
        p_x, p_y, _, w, x, y, z = self.data.qpos[0:7].tolist()
        vx, vy, vz, wx, wy, wz = self.data.qvel[0:6].tolist()
        # R[:, 0] (the body's forward axis in the world) and R[2, :] (world z in the body).
        forward = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y))
        up = (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
        v = forward[0] * vx + forward[1] * vy + forward[2] * vz
        omega = up[0] * wx + up[1] * wy + up[2] * wz
        theta = self._theta0 + (self._last_yaw - self._yaw0) + 2.0 * math.pi * self._turns
        self.state = np.array([p_x, p_y, theta, v, omega])
