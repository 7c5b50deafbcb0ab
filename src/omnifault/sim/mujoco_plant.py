"""A MuJoCo rigid-body plant of the N-wheel omni base, with its actuator faults in physics.

The plant has the interface of :class:`omnifault.sim.plant.KinematicPlant` (``reset``, ``step``,
``last_omega_actual``, ``n_wheels``), so the simulator, the detector and the controller run on it
unchanged (``plant: {type: mujoco, ...}`` in a scenario).

Model
-----
* **Chassis**: one free body (6 DOF) of mass ``chassis_mass`` with its centre of mass on the wheel
  axles; diagonal inertia ``chassis_inertia`` or, by default, that of a uniform disc of radius
  ``body_radius`` and height ``chassis_height``.
* **Wheels**: one body per wheel at ``L (cos theta_i, sin theta_i)``, axle pointing at the centre
  (``-(cos theta_i, sin theta_i, 0)``) so that a positive wheel speed moves the contact along
  ``(-sin theta_i, cos theta_i)``, the row of :attr:`RobotParams.S_body`. Each turns on a hinge
  with viscous bearing damping and a rotor armature (a geared motor's reflected inertia), driven
  by a **velocity actuator** (torque ``kv (omega_ref - omega)``) clipped to ``+-torque_limit``;
  the implicit integrator treats the actuator damping implicitly, so the servo stays stable at
  millisecond steps. The commanded speeds are held over each control period, which spans
  ``substeps`` physics steps run in one ``mj_step`` call.
* **Omni-wheel behaviour -- anisotropic contact pairs.** Each wheel is a capsule of radius ``r``
  whose axis is the axle, touching the floor plane through an explicit ``<pair>`` with
  ``condim=3`` and the **elliptic** cone. MuJoCo's plane-capsule collider orients the contact
  frame with its first tangent along the capsule axis, so the pair's two tangential coefficients
  are, in order, the friction along the axle (``friction_lateral``, small: the passive rollers
  turn) and along the rolling direction (``friction_rolling``, rubber on floor). The rim speed is
  thus imposed along the rolling direction while the wheel slides almost freely along its axle,
  with two (nearly coincident) contacts per wheel and no roller bodies. Sphere, cylinder,
  ellipsoid and box wheels were rejected: their plane contacts get a world-fixed tangent frame,
  so the anisotropy would not turn with the robot. Passive rollers would add about ten bodies,
  hinges and contacts per wheel and roller-gap bumps that are not the object of this study.

  Measured with :func:`omnifault.sim.physics_validation.validate_mujoco` (defaults, 3 wheels;
  ``omnifault validate-mujoco`` prints the current figures): steady-state **slip** (body twist
  against ``body_twist`` of the measured joint speeds) 0.1-0.2 % for pure translations and
  rotations, 0.9-1.1 % when the base translates and turns at once (there the rolling-direction
  slip is about 1 % of the rollers' lateral sliding speed, a property of MuJoCo's soft elliptic
  cone that no-slip iterations, ``impratio``, the friction ratio or the solver tolerance did not
  change); error against the commanded kinematics at most 2.6 % (slip plus the servo's droop
  under the rollers' friction load, largest at low speed); settling into 2 % within 0.2 s from
  rest with under 6 % overshoot at a 2 ms physics step. A pyramidal cone is poorly conditioned
  for such anisotropic pairs (2.1 % slip, the twist still oscillating after 2 s). The default
  physics step is 2.5 ms (40 steps per 0.1 s period): the same slip, error and settling as 2 ms
  (overshoot from rest 9 % against 6 % at 0.05 m/s, 4 % against 3 % spinning) at about 75 % of
  its cost, about 0.55 ms per 0.1 s control period here against 0.03 ms for the kinematic
  plant. A 4 ms step is cheaper still but overshoots more (27 % at 0.05 m/s, 10 % spinning);
  ``benchmarks/mujoco_missions.py`` measures the mission wall time. ``noslip_iterations`` runs
  MuJoCo's no-slip post-solver; it changed the figures by under 0.01 percentage point at about
  50 % more cost, so it is off by default. Without the armature, the first 0.1 s from rest
  slipped up to 45 mm/s (74 % overshoot at 0.05 m/s); a stiffer contact (``solref`` 0.004 s)
  damps that transient too but raises the turning slip to 1.8 %.

Faults (:class:`omnifault.model.Fault`)
---------------------------------------
* ``locked``: the motor is off and the joint is held at its angle at the onset by an equality
  constraint (a brake); the wheel skids, so its rim speed is ~0 as in the paper's model.
* ``free``: the motor is dead -- no actuator torque at all; the wheel turns freely against its
  bearing damping, so it imposes nothing on the body (unlike ``locked``): the base's momentum
  sets its speed. It keeps rolling after the onset, slows down over seconds and is dragged
  along when the driven wheels accelerate (at once by 0.25-0.3 times the sum of their speed
  changes, then further as the base turns; in closed loop on the paper's mission it spun at up
  to 8 rad/s while commanded 0). The locked-wheel model is wrong for it; the detector's
  free-spinning test (:mod:`omnifault.estimation.detector`) finds it and follows its speed.
* ``partial`` with ``gamma``: the drive keeps a fraction ``gamma`` of its speed gain (reference
  ``gamma * omega_cmd``), of its servo gain ``kv`` and of its torque limit.
* ``stuck`` with ``value``: the drive runs at ``value`` [rad/s] whatever is commanded.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.config.plant import MujocoSettings
from omnifault.model import Fault, FaultKind, FaultSchedule, RobotParams

FloatArray = NDArray[np.float64]

__all__ = ["MujocoPlant", "MujocoSettings", "build_mjcf", "physics_substeps"]

def _f(x: float) -> str:
    return repr(float(x))


def _vec(v: ArrayLike) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float).ravel())


def physics_substeps(dt: float, timestep: float) -> int:
    """Number of physics steps per control period ``dt`` (at least 1)."""
    return max(1, int(round(dt / timestep)))


def build_mjcf(params: RobotParams, settings: MujocoSettings, timestep: float) -> str:
    """MJCF text of the base (see the module notes) with physics step ``timestep`` [s]."""
    s = settings
    r, L = params.wheel_radius, params.body_radius
    if s.chassis_inertia is None:
        m, R, H = s.chassis_mass, L, s.chassis_height
        ixx = m * (3 * R**2 + H**2) / 12.0
        inertia = (ixx, ixx, 0.5 * m * R**2)
    else:
        inertia = s.chassis_inertia
    mw, hw = s.wheel_mass, s.wheel_half_width
    w_axle = 0.5 * mw * r**2
    w_perp = 0.25 * mw * r**2 + mw * (2 * hw) ** 2 / 12.0
    friction = (s.friction_lateral, s.friction_rolling, 0.005, 0.0001, 0.0001)
    brake = s.brake_timeconst if s.brake_timeconst is not None else 2.0 * timestep
    wheels, pairs, acts, eqs = [], [], [], []
    for i, th in enumerate(params.wheel_angles):
        c, sn = math.cos(th), math.sin(th)
        wheels.append(
            f'<body name="wheel{i}" pos="{_vec([L * c, L * sn, 0.0])}" '
            f'zaxis="{_vec([-c, -sn, 0.0])}">'
            f'<inertial pos="0 0 0" mass="{_f(mw)}" '
            f'diaginertia="{_vec([w_perp, w_perp, w_axle])}"/>'
            f'<joint name="wheel{i}" type="hinge" axis="0 0 1" damping="{_f(s.wheel_damping)}" '
            f'armature="{_f(s.wheel_armature)}"/>'
            f'<geom name="wheel{i}" type="capsule" size="{_vec([r, hw])}" contype="0" '
            f'conaffinity="0" rgba="0.15 0.15 0.15 1"/></body>'
        )
        pairs.append(
            f'<pair geom1="floor" geom2="wheel{i}" condim="3" friction="{_vec(friction)}" '
            f'solref="{_vec(s.solref)}" solimp="{_vec(s.solimp)}"/>'
        )
        acts.append(
            f'<velocity name="wheel{i}" joint="wheel{i}" kv="{_f(s.kv)}" forcelimited="true" '
            f'forcerange="{_vec([-s.torque_limit, s.torque_limit])}"/>'
        )
        eqs.append(
            f'<joint name="lock{i}" joint1="wheel{i}" active="false" '
            f'solref="{_vec([brake, 1.0])}" solimp="0.95 0.99 0.001 0.5 2"/>'
        )
    return (
        '<mujoco model="omni_base">'
        f'<option timestep="{_f(timestep)}" integrator="implicitfast" cone="{s.cone}" '
        f'solver="{s.solver}" iterations="{s.iterations}" tolerance="{_f(s.tolerance)}" '
        f'noslip_iterations="{s.noslip_iterations}" gravity="0 0 {_f(-s.gravity)}"/>'
        "<worldbody>"
        '<geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="0"/>'
        f'<body name="chassis" pos="0 0 {_f(r)}"><freejoint name="chassis"/>'
        f'<inertial pos="0 0 0" mass="{_f(s.chassis_mass)}" diaginertia="{_vec(inertia)}"/>'
        f'<geom type="cylinder" size="{_vec([0.8 * L, 0.5 * s.chassis_height])}" contype="0" '
        'conaffinity="0" rgba="0.3 0.5 0.8 1"/>'
        + "".join(wheels)
        + "</body></worldbody>"
        + "<contact>" + "".join(pairs) + "</contact>"
        + "<equality>" + "".join(eqs) + "</equality>"
        + "<actuator>" + "".join(acts) + "</actuator>"
        + "</mujoco>"
    )


def _yaw(quat: FloatArray) -> float:
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoPlant:
    """The omni base simulated by MuJoCo, faults applied physically (module notes).

    Parameters
    ----------
    params : RobotParams
        True geometry (wheel radius, body radius, wheel angles, speed limit).
    faults : FaultSchedule
        True faults with onset times; a fault is applied from the first physics step starting
        at or after its onset (also within a control period).
    dt : float
        Control period [s]: each :meth:`step` advances the physics by exactly ``dt``.
    settings : MujocoSettings, optional
        Physical and numerical settings (defaults if ``None``).
    rng : numpy.random.Generator, optional
        Source of the wheel-speed noise (needed only if ``wheel_std > 0``).
    wheel_std : float
        Standard deviation [rad/s] of Gaussian noise added per step to the speed reference of
        every driven wheel (as in the kinematic plant: a locked, free or stuck wheel gets none).

    Attributes
    ----------
    n_wheels : int
    last_omega_actual : (n,) ndarray
        Mean wheel joint speed over the last step [rad/s] (angle change / ``dt``).
    model, data : mujoco.MjModel, mujoco.MjData
        The compiled model and its state (read them; change them at your own risk).
    substeps : int
        Physics steps per control period.
    """

    def __init__(
        self,
        params: RobotParams,
        faults: FaultSchedule,
        dt: float,
        settings: MujocoSettings | None = None,
        rng: np.random.Generator | None = None,
        wheel_std: float = 0.0,
    ) -> None:
        if not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
        if not math.isfinite(wheel_std) or wheel_std < 0:
            raise ValueError(f"wheel_std must be a finite number >= 0 rad/s, got {wheel_std!r}")
        if wheel_std > 0 and rng is None:
            raise ValueError("wheel_std > 0 needs an rng (numpy.random.Generator)")
        if faults.n_wheels != params.n_wheels:
            raise ValueError(
                f"the fault schedule is for {faults.n_wheels} wheels but the robot has "
                f"{params.n_wheels}"
            )
        self.settings = settings if settings is not None else MujocoSettings()
        self.substeps = physics_substeps(dt, self.settings.timestep)
        timestep = dt / self.substeps
        brake = self.settings.brake_timeconst
        if brake is not None and brake < 2.0 * timestep:
            raise ValueError(
                f"brake_timeconst ({brake} s) must be at least twice the physics step "
                f"({timestep:.4g} s = dt / {self.substeps})"
            )
        if self.settings.solref[0] < 2.0 * timestep:
            raise ValueError(
                f"solref timeconst ({self.settings.solref[0]} s) must be at least twice the "
                f"physics step ({timestep:.4g} s = dt / {self.substeps}); lower "
                "settings.timestep or raise solref[0]"
            )
        self.params = params
        self.faults = faults
        self.dt = float(dt)
        self.rng = rng
        self.wheel_std = float(wheel_std)
        self.n_wheels = params.n_wheels
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(params, self.settings, timestep))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._wheel_qpos = np.array(
            [m.jnt_qposadr[m.joint(f"wheel{i}").id] for i in range(self.n_wheels)]
        )
        self._wheel_dof = np.array(
            [m.jnt_dofadr[m.joint(f"wheel{i}").id] for i in range(self.n_wheels)]
        )
        self._act = np.array([m.actuator(f"wheel{i}").id for i in range(self.n_wheels)])
        self._eq = np.array([m.equality(f"lock{i}").id for i in range(self.n_wheels)])
        self._kv = self.settings.kv
        self._tau = self.settings.torque_limit
        self._ride_height = self._settle()
        self._active: tuple[Fault, ...] | None = None
        self._gain = np.ones(self.n_wheels)  # reference scale per wheel
        self._offset = np.zeros(self.n_wheels)
        self._driven = np.ones(self.n_wheels, dtype=bool)
        self._phi = 0.0
        self.last_omega_actual = np.zeros(self.n_wheels)
        self.reset(np.zeros(3))

    # -- set-up -------------------------------------------------------------------------------

    def _settle(self) -> float:
        """Chassis height [m] at rest on its wheels (0.3 s of settling, done once)."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        steps = max(1, int(round(0.3 / self.model.opt.timestep)))
        mujoco.mj_step(self.model, d, steps)
        z = float(d.qpos[2])
        r = self.params.wheel_radius
        if not math.isfinite(z) or abs(z - r) > 0.5 * r:
            raise ValueError(
                f"the base does not rest on its wheels with these settings (ride height {z} m "
                f"for wheel radius {r} m); check solref/solimp/timestep"
            )
        return z

    def _set_motor(self, i: int, kv: float, torque: float) -> None:
        a = self._act[i]
        self.model.actuator_gainprm[a, 0] = kv
        self.model.actuator_biasprm[a, 2] = -kv
        self.model.actuator_forcerange[a] = (-torque, torque)

    def _apply_faults(self, active: tuple[Fault, ...]) -> None:
        """Configure motors and brakes for the set of active faults (only when it changes)."""
        d, m = self.data, self.model
        by_wheel = {f.index: f for f in active}
        for i in range(self.n_wheels):
            f = by_wheel.get(i)
            locked = f is not None and f.kind is FaultKind.LOCKED
            eq = self._eq[i]
            if locked and not d.eq_active[eq]:
                m.eq_data[eq, :] = 0.0
                m.eq_data[eq, 0] = d.qpos[self._wheel_qpos[i]]
                d.eq_active[eq] = 1
            elif not locked:
                d.eq_active[eq] = 0
            if f is None:
                self._set_motor(i, self._kv, self._tau)
                self._gain[i], self._offset[i], self._driven[i] = 1.0, 0.0, True
            elif f.kind is FaultKind.PARTIAL:
                g = f.effectiveness
                self._set_motor(i, g * self._kv, g * self._tau)
                self._gain[i], self._offset[i], self._driven[i] = g, 0.0, True
            elif f.kind is FaultKind.STUCK:
                self._set_motor(i, self._kv, self._tau)
                self._gain[i], self._offset[i], self._driven[i] = 0.0, f.offset, False
            else:  # locked (brake holds it) or free (dead motor): no motor torque
                self._set_motor(i, 0.0, self._tau)
                self._gain[i], self._offset[i], self._driven[i] = 0.0, 0.0, False
        self._active = active

    # -- plant interface ----------------------------------------------------------------------

    def reset(self, q0: ArrayLike) -> None:
        """Place the base at rest at pose ``q0 = [x, y, phi]`` (healthy motors, brakes off)."""
        q = np.asarray(q0, dtype=float)
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q0 must be 3 finite numbers [x, y, phi], got {q.tolist()}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        half = 0.5 * q[2]
        d.qpos[:7] = (q[0], q[1], self._ride_height, math.cos(half), 0.0, 0.0, math.sin(half))
        self._active = None
        self._apply_faults(())
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        self._phi = float(q[2])
        self.last_omega_actual = np.zeros(self.n_wheels)

    def step(self, omega_cmd: ArrayLike, t: float) -> FloatArray:
        """Hold ``omega_cmd`` [rad/s] for ``dt`` from time ``t``; return the true pose after it.

        Commands are clipped to ``+-max_wheel_speed`` as in the kinematic plant. The returned
        ``phi`` is continuous (unwrapped).
        """
        cmd = np.asarray(omega_cmd, dtype=float)
        if cmd.shape != (self.n_wheels,) or not np.all(np.isfinite(cmd)):
            raise ValueError(
                f"omega_cmd must be {self.n_wheels} finite wheel speeds [rad/s], got "
                f"{np.asarray(omega_cmd).tolist()}"
            )
        if not math.isfinite(t):
            raise ValueError(f"t must be a finite time [s], got {t}")
        wmax = self.params.max_wheel_speed
        cmd = np.clip(cmd, -wmax, wmax)
        noise = None
        if self.wheel_std > 0:
            assert self.rng is not None
            noise = self.rng.normal(0.0, self.wheel_std, self.n_wheels)
        d = self.data
        angle0 = d.qpos[self._wheel_qpos].copy()
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        for t0, steps in self._segments(t):
            active = self.faults.active(t0)
            if active != self._active:
                self._apply_faults(active)
            ref = self._gain * cmd + self._offset
            if noise is not None:
                ref = ref + noise * self._driven
            d.ctrl[self._act] = ref
            mujoco.mj_step(self.model, d, steps)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number != bad or not np.all(
            np.isfinite(d.qpos)
        ):
            raise RuntimeError(
                f"the MuJoCo simulation diverged at t = {t:.3f} s; lower settings.timestep or "
                "soften the contacts (solref/solimp)"
            )
        self.last_omega_actual = (d.qpos[self._wheel_qpos] - angle0) / self.dt
        yaw = _yaw(d.qpos[3:7])
        # unwrap: the base turns far less than pi per control period
        self._phi += math.remainder(yaw - self._phi, 2.0 * math.pi)
        return np.array([d.qpos[0], d.qpos[1], self._phi])

    def _segments(self, t: float) -> list[tuple[float, int]]:
        """``(start time, physics steps)`` of the parts of the period ``[t, t + dt)`` between
        fault onsets and ends: a fault acts from the first physics step at or after its onset
        (and ends at the first one at or after its end)."""
        h = self.dt / self.substeps
        cuts = sorted({
            math.ceil((c - t) / h - 1e-9)
            for c in self.faults.change_times()
            if t + 1e-12 < c < t + self.dt - 1e-12
        } - {0, self.substeps})
        bounds = [0, *cuts, self.substeps]
        return [(t + a * h, b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    # -- diagnostics --------------------------------------------------------------------------

    @property
    def pose(self) -> FloatArray:
        """Current true pose ``[x, y, phi]`` (``phi`` continuous)."""
        return np.array([self.data.qpos[0], self.data.qpos[1], self._phi])

    def body_velocity(self) -> FloatArray:
        """Instantaneous body-frame twist ``[vx, vy, w]`` [m/s, m/s, rad/s] of the chassis."""
        d = self.data
        yaw = _yaw(d.qpos[3:7])
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = d.qvel[0], d.qvel[1]
        # free-joint angular velocity is in the body frame; the base stays level, so its z
        # component is the yaw rate
        return np.array([c * vx + s * vy, -s * vx + c * vy, d.qvel[5]])

    def wheel_speeds(self) -> FloatArray:
        """Instantaneous wheel joint speeds [rad/s], shape ``(n,)``."""
        return self.data.qvel[self._wheel_dof].copy()
