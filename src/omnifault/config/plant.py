"""Validated settings of the plants (the ``plant:`` block of a scenario file).

``plant: kinematic`` (the default) or ``{type: kinematic, motor_tau, mismatch}``;
``{type: mujoco, mujoco: {...}}`` for the physics plant, whose settings
(:class:`MujocoSettings`) are validated here, when the file is loaded, not when the plant is
built.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import pydantic
from pydantic import Field

from omnifault.config.types import Strict

_Pos = pydantic.PositiveFloat
_NonNeg = pydantic.NonNegativeFloat


class RollerGeometry(NamedTuple):
    """Dimensions of the passive rollers of one wheel [m, rad] (see :meth:`MujocoSettings.rollers`).

    Each roller is an ellipsoid of revolution about its hinge: ``radius`` across it,
    ``half_length`` along it, its centre ``axis_radius`` from the wheel axle (so that it reaches
    the wheel radius), ``row_offset`` along the axle from the wheel's mid-plane (``+-`` for the
    two rows, 0 for one row); ``half_span`` is the angle about the axle from a roller's centre
    to its tip, ``pitch`` the angle between neighbours of one row.
    """

    radius: float
    half_length: float
    axis_radius: float
    row_offset: float
    half_span: float
    pitch: float


class MujocoSettings(pydantic.BaseModel):
    """Physical and numerical settings of :class:`MujocoPlant` (all defaulted, SI units).

    Embedded in a scenario file as ``plant: {type: mujoco, mujoco: {...}}``; unknown keys are
    refused.

    Parameters
    ----------
    wheel_model : "capsule" or "rollers"
        How an omni wheel meets the floor (module notes of :mod:`omnifault.sim.mujoco_plant`):
        ``capsule`` (default), one capsule with an anisotropic contact pair (low friction along
        the axle stands in for the rollers); ``rollers``, explicit passive rollers on hinges
        with isotropic friction, omni wheels only (a mecanum wheel is a capsule turned across
        its roller axis; a scenario with ``rollers`` and a roller angle other than 90 deg is
        refused). The ``roller_*`` settings apply to ``rollers`` only (changing one with
        ``capsule`` is refused).
    timestep : float
        Physics step [s] requested; the plant uses ``dt / round(dt / timestep)`` so that an
        integer number of physics steps spans each control period. The 2.5 ms default serves
        both wheel models (the rollers give the same figures at 1 ms; module notes).
    chassis_mass : float
        Chassis mass [kg] (wheels excluded).
    chassis_inertia : list of 3 float or None
        Diagonal chassis inertia ``[Ixx, Iyy, Izz]`` [kg m^2] about its centre; ``None`` for a
        uniform disc of radius ``body_radius`` and height ``chassis_height``.
    chassis_height : float
        Disc height [m] used for the default inertia.
    wheel_mass : float
        Mass of each wheel [kg]; its inertia is that of a uniform disc of radius ``r``.
    wheel_half_width : float
        Half length [m] of the capsule segment along the axle. The plane-capsule collider puts
        one contact at each end; a short segment keeps the two from fighting each other when
        the base turns (at 2 mm they carry opposite traction forces of several newtons).
    wheel_armature : float
        Rotor inertia reflected to the wheel axle [kg m^2] (joint armature), added to the
        wheel's own; it stays coupled when the motor is dead. The default is about a
        3e-6 kg m^2 rotor behind an 18:1 gearbox.
    wheel_damping : float
        Viscous bearing damping of each wheel joint [N m s/rad]; acts also on a free wheel.
    kv : float
        Velocity-servo gain [N m s/rad]: torque ``kv (omega_ref - omega)``.
    torque_limit : float
        Motor torque limit [N m] (the actuator force range is ``+-torque_limit``).
    friction_rolling : float
        Coulomb coefficient along the wheel's rolling direction.
    friction_lateral : float
        Coulomb coefficient along the axle (the passive rollers); must not exceed
        ``friction_rolling``.
    cone : "elliptic" or "pyramidal"
        Friction cone (see the module notes: elliptic is far better for the anisotropic pairs).
    solver : "Newton", "CG" or "PGS"
        MuJoCo constraint solver.
    iterations : int
        Maximum solver iterations per physics step.
    tolerance : float
        Solver tolerance.
    noslip_iterations : int
        Iterations of MuJoCo's no-slip post-solver (0 = off).
    solref : list of 2 float
        Contact ``[timeconst [s], dampratio]``; ``timeconst`` must be at least twice the
        physics step.
    solimp : list of 5 float
        Contact impedance ``[dmin, dmax, width [m], midpoint, power]``.
    brake_timeconst : float or None
        Time constant [s] of the brake that holds a locked wheel (a stiff equality constraint
        on the joint angle); ``None`` for the stiffest MuJoCo allows, twice the physics step.
    gravity : float
        Gravitational acceleration [m/s^2].
    roller_count : int
        Rollers per wheel, 6-24, all rows together (even for two rows). The default 10 in two
        rows of 5 is a common double-row omni wheel.
    roller_rows : 1 or 2
        Rows of rollers. Two rows are staggered by half a pitch, so a roller of one row covers
        the gap between two of the other; their centres are ``+-roller_radius`` off the wheel's
        mid-plane along the axle. One row leaves gaps (its rollers may not overlap).
    roller_radius_ratio : float
        Roller radius across its hinge over the wheel radius, in [0.05, 0.4] (default 0.24:
        24 mm rollers on a 100 mm wheel). The roller's half length along its hinge is
        ``sqrt(roller_radius * r)``, which makes its profile's curvature at the contact that of
        the wheel circle; neighbours in a row must not overlap, which bounds the ratio from
        above for a given count.
    roller_mass : float
        Mass of each roller [kg] (default 10 g), in (0, 0.1]; the wheel hub weighs
        ``wheel_mass - roller_count * roller_mass`` (must stay >= 20 % of ``wheel_mass``), so
        a wheel weighs the same in both models.
    roller_inertia : list of 2 float or None
        Roller inertia ``[I_hinge, I_across]`` [kg m^2] about its centre; ``None`` for a
        uniform ellipsoid of the roller's dimensions (5.8e-7 and 1.5e-6 kg m^2 by default).
    roller_damping : float
        Viscous damping of each roller hinge [N m s/rad], in [0, 1e-2].
    roller_frictionloss : float
        Dry (Coulomb) friction torque of each roller hinge [N m], in [0, 0.05]: a roller starts
        to turn when the floor pushes along the axle with more than
        ``roller_frictionloss / roller_radius``.
    roller_friction : float
        Isotropic Coulomb coefficient of the roller-floor contacts, in (0, 3].
    roller_shape : "ellipsoid" or "capsule"
        Collider of a roller: an ellipsoid of the dimensions above (default), or, for
        comparison, a capsule of radius ``roller_radius`` whose segment ends lie on the circle
        of radius ``r - roller_radius`` at ``+-pi / (2 roller_count)`` about the axle (the
        capsule that keeps the axle height closest to constant; see the module notes).
    """

    model_config = pydantic.ConfigDict(
        extra="forbid", frozen=True, strict=True, allow_inf_nan=False
    )

    timestep: _Pos = 0.0025
    chassis_mass: _Pos = 3.0
    chassis_inertia: tuple[_Pos, _Pos, _Pos] | None = None
    chassis_height: _Pos = 0.08
    wheel_mass: _Pos = 0.2
    wheel_half_width: _Pos = 1e-4
    wheel_armature: _NonNeg = 1e-3
    wheel_damping: _NonNeg = 0.001
    kv: _Pos = 0.5
    torque_limit: _Pos = 1.0
    friction_rolling: _Pos = 1.0
    friction_lateral: _Pos = 0.01
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    solver: Literal["Newton", "CG", "PGS"] = "Newton"
    iterations: pydantic.PositiveInt = 100
    tolerance: _Pos = 1e-8
    noslip_iterations: pydantic.NonNegativeInt = 0
    solref: tuple[_Pos, pydantic.PositiveFloat] = (0.02, 1.0)
    solimp: tuple[float, float, _Pos, float, _Pos] = (0.9, 0.95, 0.001, 0.5, 2.0)
    brake_timeconst: _Pos | None = None
    gravity: _Pos = 9.81
    wheel_model: Literal["capsule", "rollers"] = "capsule"
    roller_count: int = Field(10, ge=6, le=24)
    roller_rows: Literal[1, 2] = 2
    roller_radius_ratio: float = Field(0.24, ge=0.05, le=0.4)
    roller_mass: float = Field(0.01, gt=0.0, le=0.1)
    roller_inertia: tuple[_Pos, _Pos] | None = None
    roller_damping: float = Field(2e-5, ge=0.0, le=1e-2)
    roller_frictionloss: float = Field(1e-3, ge=0.0, le=0.05)
    roller_friction: float = Field(1.0, gt=0.0, le=3.0)
    roller_shape: Literal["ellipsoid", "capsule"] = "ellipsoid"

    @pydantic.field_validator("timestep")
    @classmethod
    def _timestep_small(cls, v: float) -> float:
        if v > 0.02:
            raise ValueError(f"timestep must be <= 0.02 s for stable contacts, got {v}")
        return v

    @pydantic.field_validator("solimp")
    @classmethod
    def _solimp_range(
        cls, v: tuple[float, float, float, float, float]
    ) -> tuple[float, float, float, float, float]:
        dmin, dmax, _, mid, _ = v
        if not (0 < dmin < 1 and 0 < dmax < 1):
            raise ValueError(f"solimp dmin and dmax must lie in (0, 1), got {dmin} and {dmax}")
        if not 0 < mid < 1:
            raise ValueError(f"solimp midpoint must lie in (0, 1), got {mid}")
        return v

    @pydantic.field_validator("friction_lateral")
    @classmethod
    def _lateral_below_rolling(cls, v: float, info: pydantic.ValidationInfo) -> float:
        rolling = info.data.get("friction_rolling")
        if rolling is not None and v > rolling:
            raise ValueError(
                f"friction_lateral ({v}) must not exceed friction_rolling ({rolling}): the "
                "rollers must slide more easily than the wheel rolls"
            )
        return v

    @pydantic.field_validator(
        "roller_inertia", "chassis_inertia", "solref", "solimp", mode="before"
    )
    @classmethod
    def _tuple_from_list(cls, v: object) -> object:
        # a YAML or JSON list; the strict tuple types refuse lists
        return tuple(v) if isinstance(v, list) else v

    @pydantic.model_validator(mode="after")
    def _rollers_fit(self) -> MujocoSettings:
        if self.wheel_model != "rollers":
            changed = [
                k for k in _ROLLER_FIELDS
                if getattr(self, k) != type(self).model_fields[k].default
            ]
            if changed:
                raise ValueError(
                    f"{', '.join(changed)} only apply to wheel_model 'rollers' (wheel_model is "
                    f"{self.wheel_model!r})"
                )
            return self
        n, rows = self.roller_count, self.roller_rows
        if rows == 2 and n % 2:
            raise ValueError(f"roller_count must be even for two rows of rollers, got {n}")
        g = self.rollers(1.0)
        if g.half_span > 0.5 * g.pitch:
            raise ValueError(
                f"roller_radius_ratio {self.roller_radius_ratio} is too large for "
                f"{n // rows} rollers per row: neighbours would overlap (each spans "
                f"{math.degrees(2 * g.half_span):.1f} deg of a {math.degrees(g.pitch):.1f} deg "
                "pitch); use fewer rollers or a smaller ratio"
            )
        if self.wheel_mass - n * self.roller_mass < 0.2 * self.wheel_mass:
            raise ValueError(
                f"roller_mass ({self.roller_mass} kg) x roller_count ({n}) leaves under 20 % of "
                f"wheel_mass ({self.wheel_mass} kg) for the hub"
            )
        return self

    def rollers(self, wheel_radius: float) -> RollerGeometry:
        """Roller dimensions for a wheel of radius ``wheel_radius`` [m] (``wheel_model: rollers``).

        The roller reaches the wheel circle (``axis_radius + radius = wheel_radius``) and its
        half length ``sqrt(radius * wheel_radius)`` gives its profile, at the contact, the
        curvature of that circle, so the axle height changes only to fourth order in the angle
        while the wheel turns over one roller (0.17 mm lower at the hand-over between the rows
        with the defaults on a 50 mm wheel).
        """
        r = float(wheel_radius)
        rho = self.roller_radius_ratio * r
        d = r - rho
        a = math.sqrt(rho * r)
        per_row = self.roller_count // self.roller_rows
        return RollerGeometry(
            radius=rho,
            half_length=a,
            axis_radius=d,
            row_offset=rho if self.roller_rows == 2 else 0.0,
            half_span=math.atan2(a, d),
            pitch=2.0 * math.pi / per_row,
        )


_ROLLER_FIELDS = tuple(k for k in MujocoSettings.model_fields if k.startswith("roller_"))


Percent = Annotated[float, Field(gt=-50, lt=50)]


class MismatchConfig(Strict):
    """The true robot off from the controller's model, in percent (calibration errors).

    ``wheel_radius_pct`` is one value for every wheel or one value per wheel (a list as long as
    ``robot.wheel_angles_deg``); ``body_radius_pct`` moves every wheel contact radially.
    """

    wheel_radius_pct: Percent | list[Percent] = 0.0
    body_radius_pct: Percent = 0.0

    def wheel_factors(self, n_wheels: int) -> list[float]:
        """True over nominal radius of each wheel."""
        v = self.wheel_radius_pct
        pct = [float(v)] * n_wheels if isinstance(v, int | float) else [float(x) for x in v]
        return [1.0 + x / 100.0 for x in pct]


class SlipConfig(Strict):
    """Wheel slip: part of a wheel's rolling speed that does not move the base.

    Each control period every driven wheel loses a random fraction of its rolling speed, the
    absolute value of a normal draw of standard deviation ``random_pct`` percent, plus
    ``directional_pct`` percent times the share of its contact speed that runs along its axle
    (the rollers' drag when the base moves sideways to that wheel).
    """

    random_pct: float = Field(0.0, ge=0, le=20.0, description="[%] per step, per wheel")
    directional_pct: float = Field(0.0, ge=0, le=20.0, description="[%] at full sideways motion")

    @property
    def active(self) -> bool:
        return self.random_pct > 0 or self.directional_pct > 0


class PlantConfig(Strict):
    """The simulated robot. ``motor_tau`` is a first-order motor lag [s]; ``max_wheel_accel``
    [rad/s^2] limits how fast each motor can change its speed (default: the robot's
    ``max_wheel_accel``; on MuJoCo the motors' torque limit acts as well)."""

    type: Literal["kinematic", "mujoco"] = "kinematic"
    motor_tau: float = Field(0.0, ge=0, le=10.0, description="first-order motor lag [s]")
    max_wheel_accel: float | None = Field(
        None, gt=0, le=1.0e5, description="motor acceleration limit [rad/s^2]"
    )
    mismatch: MismatchConfig = Field(default_factory=lambda: MismatchConfig())
    slip: SlipConfig = Field(default_factory=lambda: SlipConfig())
    mujoco: MujocoSettings | None = Field(
        default=None, description="physics settings (plant type mujoco only)"
    )

    @pydantic.model_validator(mode="after")
    def _mujoco_settings_need_mujoco(self) -> PlantConfig:
        if self.mujoco is not None and self.type != "mujoco":
            raise ValueError("plant.mujoco settings are given but plant.type is 'kinematic'")
        return self

    def mujoco_settings(self) -> MujocoSettings:
        """The physics settings in force (defaults when none were given)."""
        return self.mujoco if self.mujoco is not None else MujocoSettings()
