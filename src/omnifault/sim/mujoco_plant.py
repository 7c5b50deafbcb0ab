"""A MuJoCo rigid-body plant of an N-wheel omnidirectional base (omni or mecanum wheels, any
geometry of :class:`omnifault.model.RobotParams`), with its actuator faults in physics.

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
  ``(-sin theta_i, cos theta_i)``, the row of :attr:`RobotParams.S_body` (a wheel list: at each
  wheel's contact point ``(x, y)`` with its own radius, hinge along ``-a``, the axle of
  :mod:`omnifault.model.geometry`; mecanum wheels below). Each turns on a hinge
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
  so the anisotropy would not turn with the robot. This is the default model
  (``wheel_model: capsule``); explicit rollers are the other (below).

  Measured with ``benchmarks/mujoco_validation.py`` (defaults, 3 wheels; ``omnifault
  validate-mujoco`` runs it and prints the current figures): steady-state **slip** (body twist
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

Mecanum wheels (capsule model)
------------------------------
A wheel with roller angle ``alpha`` (:mod:`omnifault.model.geometry`) lets its contact slide
freely across the roller axis ``n = (sin(delta + alpha), -cos(delta + alpha))`` and imposes
``n . v_c = r omega sin(alpha)`` along it. The capsule model builds exactly that constraint: the
capsule and its hinge are turned about the vertical so that the capsule's axis -- the
low-friction first tangent of its contact frame -- lies across ``n`` (hinge ``z x n``, times the
sign of ``sin alpha``), and the grip runs along ``n``. Turning at ``omega'`` the capsule moves its
contact by ``r omega'`` along ``n``, so the joint turns at ``omega' = omega |sin alpha|``:
:class:`WheelMount` ``gear = 1 / |sin alpha|`` is the actuator's gear (the servo's reference,
gain and torque limit stay in wheel units, and joint torque is ``gear`` times motor torque, the
same power), the joint's damping and armature are reflected by ``gear^2`` and the wheel's axle
inertia is topped up to ``gear^2`` times its own through the armature;
``last_omega_actual`` and :meth:`MujocoPlant.wheel_speeds` report wheel speeds (joint speed
times ``gear``). For an omni wheel (``alpha = 90 deg``) ``gear`` is exactly 1 and the capsule is
the one above; the radial form builds the MJCF it always did, byte for byte. Faults act on the
joint as for omni wheels. Measured (``python benchmarks/mujoco_validation.py --preset
mecanum4``): 0.04-0.13 % slip and 0.3-0.4 % speed error (0.00 deg of direction error) in pure
translations and rotation, 0.9 % slip when translating and turning, time constant 0.02-0.05 s,
settled within 0.17 s. Explicit rollers at 45 deg are not built: ``wheel_model: rollers`` is
refused for a wheel whose roller angle is not 90 deg (naming the wheel).

Over-actuated bases (four wheels) and faults
--------------------------------------------
Three wheels fix the twist; a fourth that fails does not leave the others consistent. A free
wheel constrains nothing: the base follows the three working wheels (1.5-4.6 % from
:func:`omnifault.model.fault_twist_map`'s free model under ``mixed``) and the dead wheel is
dragged round at its rolling speed. A locked wheel is braked exactly, but the three soft servos
(``kv`` 0.5 N m s/rad) push against its friction, so it skids a little and the base goes most
of the way from the healthy motion to the locked-constraint model (forward 0.3 m/s, wheel 1
locked: 9 % from the model on ``mecanum4``, 4 % on ``omni4-x``, about 50 % from the healthy
motion; under ``mixed`` at 90 % of the wheel speed limit on ``mecanum4`` 46 %). Partial and
stuck wheels fight the others the same way (their servo yields: a wheel stuck at 5 rad/s turns
at 4.1-4.3 rad/s). The validation's four-wheel fault checks therefore ask that the base moves
towards each fault's model, that the locked contact slows and that the free one matches.

Passive rollers (``wheel_model: rollers``)
------------------------------------------
An off-model check of the detector and controller (they were tuned on the kinematics): the
wheel's lateral freedom comes from rollers that turn, not from a friction coefficient.

* **Geometry** (:meth:`MujocoSettings.rollers`): each wheel body is a hub on the same driven
  hinge, carrying ``roller_count`` roller bodies (default 10, two rows of 5 staggered by half a
  pitch, 36 deg, so that a roller of one row spans the gap of the other). Roller ``k`` sits at
  angle ``2 pi k / N`` about the axle, ``r - rho`` from it and ``+-rho`` along it (alternating
  rows), on a **hinge tangent to the wheel circle** (perpendicular to the axle and to the
  radius), with viscous damping ``roller_damping`` and dry friction ``roller_frictionloss``.
  Its collider is an **ellipsoid** of revolution about the hinge, radius ``rho =
  roller_radius_ratio * r`` (12 mm) across and half length ``sqrt(rho r)`` (24.5 mm) along:
  its crest reaches the wheel radius and its profile has the curvature of the wheel circle
  there, so the axle height varies only to fourth order in the angle (0.17 mm lower at the
  hand-over between the rows). Neighbours of a row may not overlap (checked); the two rows,
  ``2 rho`` apart, overlap in angle. Masses: 10 g rollers with the inertia of a uniform
  ellipsoid (5.8e-7 / 1.5e-6 kg m^2), the hub ``wheel_mass - N m_roller``, so a wheel weighs
  what the capsule wheel weighs.
* **Contacts**: one explicit ``<pair>`` per roller and the floor, ``condim=3``, elliptic cone,
  **isotropic** friction ``roller_friction`` (1.0), the capsule's ``solref``/``solimp``. The
  plane-ellipsoid collider is MuJoCo's smooth convex one (one contact); rollers away from the
  floor are culled by their bounding sphere, so 1-2 contacts per wheel are solved.
* **Friction of the rollers**: 1e-3 N m dry friction per hinge: a roller starts to turn when
  the floor pushes 0.08 N along the axle, 0.7 % of the static wheel load (the capsule's
  ``friction_lateral`` is 1 %), plus 2e-5 N m s/rad of viscous damping.
* **Why ellipsoids**: the best capsule roller (segment ends on the circle of radius ``r -
  rho`` at ``+-pi / 2N``; ``roller_shape: capsule``) dips 0.47 mm mid-roller and at the
  hand-over, spheres would dip 1.9 mm; measured with capsule rollers: 0.24 mm peak-to-peak
  chassis height at 0.5 m/s (ellipsoids 0.13 mm, the capsule wheel 0.08 mm), 0.7 % slip in
  pure translation (0.5 %), 15 % twist ripple (7 %), and a dead (``free``) wheel that sits in
  a dip instead of being dragged round (-0.02 rad/s against -1.9), failing the free-wheel
  checks. One row of 6 rollers with gaps: 0.78 mm height ripple and 24 % twist ripple.
* **Physics step**: the 2.5 ms default serves both models. Rollers at 1 ms give the same
  slip, error and fault figures (to 0.01 point; ripple 6.8 % against 7.2 %), 5 ms too (ripple
  7.7 %); full-speed command reversals with stiff servos (``kv`` 5-20 N m s/rad), 2 g rollers,
  1e-8 kg m^2 roller inertia and steps up to 10 ms ran without a MuJoCo warning. The rollers
  model has ``6 + n (1 + N)`` dofs (39 for 3 wheels) and uses MuJoCo's sparse constraint
  Jacobian (30-40 % faster here than the dense one MuJoCo picks below 60 dofs). Cost per
  0.1 s control period (``time_plants``, median of 5 interleaved repeats of 300 steps, 2
  shared cores at load 2.5): **capsule 0.64 ms, rollers 1.23 ms** (x1.9); 0.98 ms without
  the hinge friction and damping (the dry friction adds 30 constraint rows), 0.87 ms at a
  5 ms step.

Measured with ``python benchmarks/mujoco_rollers.py`` (:func:`validate_mujoco` on both models:
defaults, 3 wheels, 2 s from rest sampled at 0.01 s, steady state over the last 0.5 s; slip,
error, overshoot and ripple -- the largest twist deviation from its mean over that window --
in %, settling into 2 % in s)::

                                capsule              |             rollers
  command             slip   err settle  over ripple |   slip   err settle  over ripple
  forward 0.5 m/s     0.11  0.46   0.09   1.3   0.26 |   0.48  1.09   0.09   0.4   0.40
  sideways 0.5 m/s    0.14  0.47   0.13   0.3   0.00 |   0.50  1.18   0.12   0.4   0.48
  diagonal            0.13  0.47   0.12   0.6   0.26 |   0.50  1.19   0.12   0.8   0.61
  slow 0.05 m/s       0.18  1.94   0.08   9.0   0.00 |   0.80  3.43   1.74   6.3   2.05
  spin 2 rad/s        0.18  0.38   0.06   4.2   0.00 |   0.48  0.92   2.00   2.2   7.15
  arc                 0.89  2.01   0.09   0.7   0.00 |   1.43  2.55   2.00   3.6   3.81
  mixed               1.14  2.56   0.10   0.5   0.00 |   2.31  2.65   2.00   3.5   4.00
  fast (90 % limit)   0.10  0.40   0.20   0.2   0.15 |   0.42  0.93   0.20   0.3   0.34

  faults on wheel 3 under 'mixed': error % against the fault's model (``free`` against the
  locked one), wheel joint speed [rad/s], rim speed [m/s], distance from the locked run [m]

                             capsule            |            rollers
  fault   model      err   wheel     rim   lock |    err   wheel     rim   lock
  healthy healthy   2.56 -12.479 -0.6253  0.285 |   2.65 -12.448 -0.6233  0.294
  locked  locked    0.82  -0.000 -0.0007  0.000 |   3.59  -0.000 -0.0053  0.000
  free    locked   79.31  -4.351 -0.2189  0.129 |  36.07  -1.870 -0.0969  0.068
  partial partial   1.57  -6.254 -0.3138  0.216 |   3.03  -6.229 -0.3108  0.215
  stuck   stuck     0.60   4.975  0.2483  0.250 |   1.42   4.955  0.2463  0.250

What the rollers change, and why:

* **Translation slip 0.5 %** (capsule 0.1-0.2 %): the soft contact rolls at mid-penetration,
  ``r - depth / 2``, and one roller carries a wheel's load (0.43-0.47 mm deep) where the
  capsule's two contacts share it (0.19 mm): 0.45 % against 0.19 % shorter rolling radius. It
  scales with the contact's ``solref`` time constant (rollers 0.2 % at 0.01 s, 0.9 % at 0.04 s;
  capsule 0.02 % and 0.4 %).
* **Twist ripple when turning** (7 % spinning, 4 % in the arcs): the contact alternates
  between the rows, ``+-rho`` along the axle, so the wheel's lever arm about the centre is
  ``L +- 12 mm`` (6 %); real double-row wheels do this. It is why the turning rows never stay
  within the 2 % settling band (``settle`` 2.00 s = the end of the run) and why their slip
  against the nominal kinematics is 1.4-2.3 %.
* **Servo droop at low speed**: the rollers' dry friction is a constant load, 2.7 % droop at
  0.05 m/s, which takes that row's error to 3.4 %, above the validation's 3 % tolerance (2.8 %
  without hinge friction and damping). The fault checks pass.
* **Faults**: the locked wheel's rollers keep turning (its lateral freedom is intact), but the
  braked wheel stands on one roller of one row, 12 mm off the mid-plane, for good: its contact
  is at ``L +- 12 mm`` where the locked model puts it at ``L``, so the rim speed at ``L`` reads
  5 mm/s and the twist is 3.6 % off the locked model (capsule 0.8 %), by an amount that
  depends on the row the wheel stopped on. A free wheel is dragged round at 1.9 rad/s (4.4
  with the capsule): with two driven wheels one direction of the base is set by drag and
  inertia, and the rollers change both.

In closed loop (same script, fault-aware controller, the 9 built-in scenarios with ``paper`` and
``paper-obstacles`` in modes 0-3 and ``paper`` with a free-spinning wheel 1-3: 18 missions) the
rollers give what the capsule gives: 17/18 completed (the double fault stops, as it should),
15/15 faults isolated, no false alarm, no collision, 1.3x the wall time. With stiff servos
(``--stiff``: ``kv`` 5 N m s/rad, 3 N m) both models fall to 12/18, locked wheels taken for
partial ones and the base stopped as uncontrollable; on the rollers one locked wheel is isolated
as the wrong wheel (``paper-obstacles`` mode 2). The detector and controller were left as
they are.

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

With rollers every fault acts on the wheel (hub) joint alone, as above; the rollers of a
failed wheel stay free on their hinges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.config.plant import MujocoSettings
from omnifault.model import Fault, FaultKind, FaultSchedule, RobotParams

FloatArray = NDArray[np.float64]

__all__ = [
    "MujocoPlant", "MujocoSettings", "WheelMount", "build_mjcf", "physics_substeps",
    "wheel_mounts",
]

def _f(x: float) -> str:
    return repr(float(x))


def _vec(v: ArrayLike) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float).ravel())


def physics_substeps(dt: float, timestep: float) -> int:
    """Number of physics steps per control period ``dt`` (at least 1)."""
    return max(1, int(round(dt / timestep)))


@dataclass(frozen=True)
class WheelMount:
    """Where and how one wheel body is built: contact point ``(x, y)`` [m] on the body, the
    unit ``hinge_axis`` of its joint (body frame) and ``gear``, wheel speed per joint speed.

    For an omni wheel the hinge is the axle and ``gear`` is 1. For a mecanum wheel (roller
    angle ``alpha``) the capsule's hinge runs across the roller axis ``n`` and turns at
    ``omega |sin alpha|`` (``gear = 1 / |sin alpha|``), see the module notes.
    """

    x: float
    y: float
    hinge_axis: tuple[float, float, float]
    gear: float
    roller_angle: float


def wheel_mounts(params: RobotParams) -> list[WheelMount]:
    """:class:`WheelMount` of every wheel of ``params`` (either form of :class:`RobotParams`)."""
    if params.wheels is None:
        L = params.body_radius
        return [
            WheelMount(L * math.cos(th), L * math.sin(th),
                       (-math.cos(th), -math.sin(th), 0.0), 1.0, 0.5 * math.pi)
            for th in params.wheel_angles
        ]  # fmt: skip
    out = []
    for w in params.wheels:
        sa = math.sin(w.roller_angle)
        sign = 1.0 if sa > 0 else -1.0
        # n = sign (sin(d + a), -cos(d + a)) is the roller axis the wheel drives along; the
        # hinge z x n = sign (cos(d + a), sin(d + a)) makes a positive joint speed move the base
        # along +n, and the capsule's axis (its low-friction direction) lies across n
        beta = w.drive_angle + w.roller_angle
        axis = (sign * math.cos(beta), sign * math.sin(beta), 0.0)
        gear = 1.0 / abs(sa)  # exactly 1 for omni wheels
        out.append(WheelMount(w.x, w.y, axis, gear, w.roller_angle))
    return out


def build_mjcf(
    params: RobotParams,
    settings: MujocoSettings,
    timestep: float,
    wheel_radii: ArrayLike | None = None,
) -> str:
    """MJCF text of the base (see the module notes) with physics step ``timestep`` [s];
    ``wheel_radii`` (n,) [m] gives each wheel its own radius (default ``params.wheel_radius``),
    each axle at its own height above the floor."""
    mounts = wheel_mounts(params)
    if settings.wheel_model == "rollers":
        for i, mount in enumerate(mounts):
            if mount.gear != 1.0:
                raise ValueError(
                    "plant.mujoco.wheel_model = rollers builds omni wheels only (roller angle 90 "
                    f"deg); wheel {i + 1} has a {math.degrees(mount.roller_angle):g} deg roller "
                    "angle: use wheel_model capsule"
                )
    s = settings
    r, L = params.wheel_radius, params.body_radius
    radii = (
        np.array([w.radius for w in params.as_wheels()]) if wheel_radii is None
        else np.asarray(wheel_radii, dtype=float)
    )  # fmt: skip
    if radii.shape != (params.n_wheels,) or np.any(radii <= 0) or not np.isfinite(radii).all():
        raise ValueError(f"wheel_radii must be {params.n_wheels} radii > 0 m")
    if s.chassis_inertia is None:
        m, R, H = s.chassis_mass, L, s.chassis_height
        ixx = m * (3 * R**2 + H**2) / 12.0
        inertia = (ixx, ixx, 0.5 * m * R**2)
    else:
        inertia = s.chassis_inertia
    brake = s.brake_timeconst if s.brake_timeconst is not None else 2.0 * timestep
    wheel = _capsule_wheel if s.wheel_model == "capsule" else _roller_wheel
    # with rollers the tree has 30-40 dofs, each roller touching only its wheel: the sparse
    # constraint Jacobian solves about 30 % faster than the dense one MuJoCo picks below 60
    jacobian = ' jacobian="sparse"' if s.wheel_model == "rollers" else ""
    wheels, pairs, acts, eqs = [], [], [], []
    for i, mount in enumerate(mounts):
        ri = float(radii[i])
        inner, wheel_pairs = wheel(i, ri, s, mount.gear)
        wheels.append(
            f'<body name="wheel{i}" pos="{_vec([mount.x, mount.y, ri - r])}" '
            f'zaxis="{_vec(mount.hinge_axis)}">' + inner + "</body>"
        )
        pairs += wheel_pairs
        gear = "" if mount.gear == 1.0 else f' gear="{_f(mount.gear)}"'
        acts.append(
            f'<velocity name="wheel{i}" joint="wheel{i}" kv="{_f(s.kv)}"{gear} forcelimited="true" '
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
        f'noslip_iterations="{s.noslip_iterations}" gravity="0 0 {_f(-s.gravity)}"{jacobian}/>'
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


def _wheel_joint(i: int, s: MujocoSettings, gear: float = 1.0, axle_inertia: float = 0.0) -> str:
    # the joint turns at omega / gear: damping and rotor inertia reflected by gear^2, and the
    # wheel's own axle inertia (in the body) topped up to gear^2 times it in the armature
    g2 = gear * gear
    armature = s.wheel_armature * g2 + (g2 - 1.0) * axle_inertia
    return (
        f'<joint name="wheel{i}" type="hinge" axis="0 0 1" '
        f'damping="{_f(s.wheel_damping * g2)}" armature="{_f(armature)}"/>'
    )


def _capsule_wheel(
    i: int, r: float, s: MujocoSettings, gear: float = 1.0
) -> tuple[str, list[str]]:
    """Body contents (wheel frame: z = hinge) and floor pair of capsule wheel ``i``; ``gear``
    is ``1 / sin(roller angle)`` (module notes: mecanum wheels)."""
    mw, hw = s.wheel_mass, s.wheel_half_width
    w_axle = 0.5 * mw * r**2
    w_perp = 0.25 * mw * r**2 + mw * (2 * hw) ** 2 / 12.0
    friction = (s.friction_lateral, s.friction_rolling, 0.005, 0.0001, 0.0001)
    inner = (
        f'<inertial pos="0 0 0" mass="{_f(mw)}" '
        f'diaginertia="{_vec([w_perp, w_perp, w_axle])}"/>'
        + _wheel_joint(i, s, gear, w_axle)
        + f'<geom name="wheel{i}" type="capsule" size="{_vec([r, hw])}" contype="0" '
        f'conaffinity="0" rgba="0.15 0.15 0.15 1"/>'
    )
    pair = (
        f'<pair geom1="floor" geom2="wheel{i}" condim="3" friction="{_vec(friction)}" '
        f'solref="{_vec(s.solref)}" solimp="{_vec(s.solimp)}"/>'
    )
    return inner, [pair]


def _roller_wheel(
    i: int, r: float, s: MujocoSettings, gear: float = 1.0
) -> tuple[str, list[str]]:
    """Body contents (wheel frame: z = axle) and floor pairs of roller wheel ``i``: a hub and
    ``roller_count`` rollers on hinges tangent to the wheel circle (omni wheels: ``gear`` 1)."""
    assert gear == 1.0
    g = s.rollers(r)
    rho, a, d, z = g.radius, g.half_length, g.axis_radius, g.row_offset
    n = s.roller_count
    mr = s.roller_mass
    if s.roller_shape == "ellipsoid":
        shape = f'type="ellipsoid" size="{_vec([rho, rho, a])}"'
        inertia = (0.4 * mr * rho**2, 0.2 * mr * (rho**2 + a**2))  # uniform, (rho, rho, a)
    else:
        # segment ends on the circle of radius r - rho at +-beta about the axle: the axle
        # height dips by (r - rho)(1 - cos beta) both mid-roller and at the hand-over (pi / n)
        beta = 0.5 * math.pi / n
        h = (r - rho) * math.sin(beta)
        d = (r - rho) * math.cos(beta)
        shape = f'type="capsule" size="{_vec([rho, h])}"'
        # uniform solid cylinder of radius rho and length 2 (h + rho)
        length = 2.0 * (h + rho)
        inertia = (0.5 * mr * rho**2, mr * (3.0 * rho**2 + length**2) / 12.0)
    i_hinge, i_across = s.roller_inertia if s.roller_inertia is not None else inertia
    mh = s.wheel_mass - n * mr
    # hub: a uniform disc out to the roller hinges, as wide as the rows are apart
    h_axle = 0.5 * mh * d**2
    h_perp = 0.25 * mh * d**2 + mh * (2 * z) ** 2 / 12.0
    friction = (s.roller_friction, s.roller_friction, 0.005, 0.0001, 0.0001)
    rollers, pairs = [], []
    for k in range(n):
        psi = 2.0 * math.pi * k / n
        zk = z if k % 2 == 0 else -z  # two rows staggered by half a pitch (z = 0: one row)
        name = f"roller{i}_{k}"
        rollers.append(
            f'<body name="{name}" pos="{_vec([d * math.cos(psi), d * math.sin(psi), zk])}" '
            f'zaxis="{_vec([-math.sin(psi), math.cos(psi), 0.0])}">'
            f'<inertial pos="0 0 0" mass="{_f(mr)}" '
            f'diaginertia="{_vec([i_across, i_across, i_hinge])}"/>'
            f'<joint name="{name}" type="hinge" axis="0 0 1" damping="{_f(s.roller_damping)}" '
            f'frictionloss="{_f(s.roller_frictionloss)}"/>'
            f'<geom name="{name}" {shape} contype="0" conaffinity="0" '
            'rgba="0.1 0.1 0.1 1"/></body>'
        )
        pairs.append(
            f'<pair geom1="floor" geom2="{name}" condim="3" friction="{_vec(friction)}" '
            f'solref="{_vec(s.solref)}" solimp="{_vec(s.solimp)}"/>'
        )
    inner = (
        f'<inertial pos="0 0 0" mass="{_f(mh)}" '
        f'diaginertia="{_vec([h_perp, h_perp, h_axle])}"/>'
        + _wheel_joint(i, s)
        + f'<geom name="wheel{i}" type="cylinder" size="{_vec([0.8 * d, max(z, 0.25 * rho)])}" '
        'contype="0" conaffinity="0" rgba="0.6 0.6 0.6 1"/>'
        + "".join(rollers)
    )
    return inner, pairs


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
    path_samples : int
        With ``path_samples > 0`` each :meth:`step` records the base's pose every
        ``max(1, substeps // path_samples)`` physics steps (and at the end) in ``last_path``
        (rows ``[t, x, y, phi]``), for the clearance to moving obstacles between control steps.
    """

    def __init__(
        self,
        params: RobotParams,
        faults: FaultSchedule,
        dt: float,
        settings: MujocoSettings | None = None,
        rng: np.random.Generator | None = None,
        wheel_std: float = 0.0,
        *,
        wheel_radii: ArrayLike | None = None,
        max_wheel_accel: float | None = None,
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
        if max_wheel_accel is not None and not (
            math.isfinite(max_wheel_accel) and max_wheel_accel > 0
        ):
            raise ValueError(f"max_wheel_accel must be > 0 rad/s^2, got {max_wheel_accel!r}")
        # the servo reference moves at most this much per physics step (None: at once)
        self._ref_step = None if max_wheel_accel is None else float(max_wheel_accel) * timestep
        self.model = mujoco.MjModel.from_xml_string(
            build_mjcf(params, self.settings, timestep, wheel_radii)
        )
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._wheel_qpos = np.array(
            [m.jnt_qposadr[m.joint(f"wheel{i}").id] for i in range(self.n_wheels)]
        )
        self._wheel_dof = np.array(
            [m.jnt_dofadr[m.joint(f"wheel{i}").id] for i in range(self.n_wheels)]
        )
        n_rollers = self.settings.roller_count if self.settings.wheel_model == "rollers" else 0
        self._roller_dof = np.array(
            [[m.jnt_dofadr[m.joint(f"roller{i}_{k}").id] for k in range(n_rollers)]
             for i in range(self.n_wheels)],
            dtype=int,
        ).reshape(self.n_wheels, n_rollers)
        self._act = np.array([m.actuator(f"wheel{i}").id for i in range(self.n_wheels)])
        # wheel speed per joint speed (1 for omni wheels; mecanum: module notes)
        self._gear = np.array([w.gear for w in wheel_mounts(params)])
        self._limits = params.wheel_speed_limits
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
        self.path_samples = 0
        self.last_path = np.zeros((0, 4))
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

        Commands are clipped to each wheel's speed limit as in the kinematic plant; with
        ``max_wheel_accel`` the servo reference ramps towards them at that rate. The returned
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
        cmd = np.clip(cmd, -self._limits, self._limits)
        noise = None
        if self.wheel_std > 0:
            assert self.rng is not None
            noise = self.rng.normal(0.0, self.wheel_std, self.n_wheels)
        d = self.data
        angle0 = d.qpos[self._wheel_qpos].copy()
        bad = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        path: list[tuple[float, float, float, float]] = []
        for t0, steps in self._segments(t):
            active = self.faults.active(t0)
            if active != self._active:
                self._apply_faults(active)
            ref = self._gain * cmd + self._offset
            if noise is not None:
                ref = ref + noise * self._driven
            if self._ref_step is not None:
                self._step_ramped(ref, t0, steps, path)
                continue
            d.ctrl[self._act] = ref
            if self.path_samples:
                self._step_sampled(t0, steps, path)
            else:
                mujoco.mj_step(self.model, d, steps)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number != bad or not np.all(
            np.isfinite(d.qpos)
        ):
            raise RuntimeError(
                f"the MuJoCo simulation diverged at t = {t:.3f} s; lower settings.timestep or "
                "soften the contacts (solref/solimp)"
            )
        self.last_omega_actual = self._gear * (d.qpos[self._wheel_qpos] - angle0) / self.dt
        yaw = _yaw(d.qpos[3:7])
        # unwrap: the base turns far less than pi per control period
        self._phi += math.remainder(yaw - self._phi, 2.0 * math.pi)
        if self.path_samples:
            self.last_path = np.array(path, dtype=float).reshape(-1, 4)
        return np.array([d.qpos[0], d.qpos[1], self._phi])

    def _step_ramped(
        self, ref: FloatArray, t0: float, steps: int,
        path: list[tuple[float, float, float, float]],
    ) -> None:
        """``steps`` physics steps with the servo reference ramping towards ``ref`` at the
        motors' acceleration limit (and the pose recorded as :meth:`_step_sampled` does)."""
        d = self.data
        h = self.dt / self.substeps
        stride = max(1, self.substeps // self.path_samples) if self.path_samples else 0
        assert self._ref_step is not None
        for i in range(1, steps + 1):
            cur = d.ctrl[self._act]
            d.ctrl[self._act] = np.clip(ref, cur - self._ref_step, cur + self._ref_step)
            mujoco.mj_step(self.model, d, 1)
            if stride and (i % stride == 0 or i == steps):
                phi = self._phi + math.remainder(_yaw(d.qpos[3:7]) - self._phi, 2.0 * math.pi)
                path.append((t0 + i * h, float(d.qpos[0]), float(d.qpos[1]), phi))

    def _step_sampled(
        self, t0: float, steps: int, path: list[tuple[float, float, float, float]]
    ) -> None:
        """``steps`` physics steps from ``t0``, the pose recorded every few of them (the
        same physics as one ``mj_step`` call of ``steps``)."""
        d = self.data
        h = self.dt / self.substeps
        stride = max(1, self.substeps // self.path_samples)
        done = 0
        while done < steps:
            n = min(stride, steps - done)
            mujoco.mj_step(self.model, d, n)
            done += n
            phi = self._phi + math.remainder(_yaw(d.qpos[3:7]) - self._phi, 2.0 * math.pi)
            path.append((t0 + done * h, float(d.qpos[0]), float(d.qpos[1]), phi))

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
        return self._gear * self.data.qvel[self._wheel_dof]

    def roller_speeds(self) -> FloatArray:
        """Instantaneous roller hinge speeds [rad/s] relative to their wheel, shape
        ``(n, roller_count)`` (``(n, 0)`` for the capsule model)."""
        return self.data.qvel[self._roller_dof].copy()
