"""Waypoint missions in modes 0-3: the fault is a switch of Gamma at a given step.

The plant is the exact kinematics with the true Gamma; the controller is told the fault at
the same step (an oracle: detection is tested elsewhere). Every mission must reach every
waypoint within the tolerance, keep every clearance (footprint included) positive and apply
a fresh plan at every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from omnifault.control import NMPC, NMPCSettings, WaypointReference
from omnifault.model import Obstacle, RobotParams, clearance, mode_gamma, step_exact

P = RobotParams()
FOOTPRINT = 0.25
PAPER = [[2.0, 0.0], [4.0, 2.0], [2.0, 4.0], [0.0, 4.0], [0.0, 2.0]]
#: one obstacle centred on each of the first four legs of the paper's path
ON_PATH = [
    Obstacle(1.0, 0.0, 0.3),
    Obstacle(3.0, 1.0, 0.3),
    Obstacle(3.0, 3.0, 0.3),
    Obstacle(1.0, 4.0, 0.2),
]


@dataclass
class Mission:
    reached: int = 0
    total: int = 0
    steps: int = 0
    min_clearance: float = math.inf
    bad_steps: list[str] = field(default_factory=list)
    fault_pose: np.ndarray | None = None
    yaw_rate_at_fault: float = 0.0
    failed_wheel_max_cmd: float = 0.0


_CONTROLLERS: dict[str, NMPC] = {}


def controller(settings: NMPCSettings) -> NMPC:
    key = settings.model_dump_json()
    if key not in _CONTROLLERS:
        _CONTROLLERS[key] = NMPC(P, settings, FOOTPRINT)
    return _CONTROLLERS[key]


def fly(
    waypoints: list[list[float]],
    obstacles: list[Obstacle],
    mode: int,
    fault_step: int,
    settings: NMPCSettings | None = None,
    max_steps: int = 900,
) -> Mission:
    """The minimal closed loop: reference -> NMPC -> exact plant with the true Gamma."""
    s = settings or NMPCSettings()
    mpc = controller(s)
    mpc.reset()
    mpc.set_obstacles(obstacles)
    x = np.zeros(3)
    ref = WaypointReference(np.array(waypoints), x, s, tolerance=0.10)
    out = Mission(total=ref.n_waypoints)
    for k in range(max_steps):
        gamma = mode_gamma(mode if k >= fault_step else 0)
        r = ref.update(x)
        if ref.done:
            break
        u, info = mpc.make_step(x, r, gamma)
        if not info.ok:
            out.bad_steps.append(f"step {k}: {info.status} ({info.message})")
        if k == fault_step:
            out.fault_pose = x.copy()
        if k == fault_step - 1:
            out.yaw_rate_at_fault = float((P.wheel_radius * P.S_body_pinv @ u)[2])
        if mode and k >= fault_step:
            out.failed_wheel_max_cmd = max(out.failed_wheel_max_cmd, abs(float(u[mode - 1])))
        x = step_exact(P, x, u, s.dt, gamma)
        if obstacles:
            out.min_clearance = min(
                out.min_clearance, float(clearance(x, obstacles, FOOTPRINT).min())
            )
        out.steps = k + 1
    ref.update(x)
    out.reached = ref.reached
    return out


def check(m: Mission) -> None:
    assert m.reached == m.total, f"reached {m.reached}/{m.total} waypoints in {m.steps} steps"
    assert m.min_clearance > 0.0
    assert not m.bad_steps, m.bad_steps[:5]
    assert m.failed_wheel_max_cmd == 0.0


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
@pytest.mark.parametrize("obstacles", ["free", "on-path"])
def test_paper_mission(mode: int, obstacles: str) -> None:
    """The paper's five waypoints, fault at t = 10 s (path-following reference, N = 30)."""
    obs = ON_PATH if obstacles == "on-path" else []
    m = fly(PAPER, obs, mode, fault_step=100)
    check(m)
    assert m.steps < 600  # no stall: about 40 s at the nominal path speed


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_paper_mission_setpoint_mode(mode: int) -> None:
    """The paper's own reference (current waypoint as set-point), fault at t = 3 s."""
    s = NMPCSettings(reference="setpoint")
    check(fly(PAPER, ON_PATH, mode, fault_step=30, settings=s))


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_fault_just_before_obstacle(mode: int) -> None:
    """Straight leg with an obstacle centred on it; the wheel fails 0.6 m before the
    obstacle's inflated disc (the robot has to go round it as a non-holonomic base)."""
    obs = [Obstacle(2.0, 0.0, 0.3)]
    m = fly([[4.0, 0.0]], obs, mode, fault_step=27)
    assert m.fault_pose is not None
    gap = float(clearance(m.fault_pose, obs, FOOTPRINT)[0])
    assert 0.3 < gap < 1.0
    check(m)


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_fault_while_turning(mode: int) -> None:
    """Waypoints with headings: the robot turns at the first corner (heading 0 -> 90 deg)
    and the wheel fails in the middle of the turn, next to an obstacle."""
    wps = [[1.5, 0.0, 0.0], [1.5, 1.5, math.pi / 2], [0.0, 1.5, math.pi]]
    obs = [Obstacle(1.5, 0.8, 0.2)]
    m = fly(wps, obs, mode, fault_step=60)
    assert abs(m.yaw_rate_at_fault) > 0.05  # it is turning when the wheel fails
    check(m)


def _random_mission(
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[Obstacle], np.ndarray, np.ndarray, int]:
    """Four random waypoints, 1-4 obstacles near the legs (waypoints and start kept clear),
    a locked, partial or stuck fault of a random wheel at a random step."""
    wps = np.cumsum(rng.uniform(-2.5, 2.5, size=(4, 2)), axis=0)
    pts = np.vstack([[0.0, 0.0], wps])
    obs: list[Obstacle] = []
    for _ in range(200):
        if len(obs) == 4:
            break
        leg = int(rng.integers(0, 4))
        c = pts[leg] + rng.uniform(0.3, 0.7) * (pts[leg + 1] - pts[leg]) + rng.normal(0, 0.15, 2)
        o = Obstacle(float(c[0]), float(c[1]), float(rng.uniform(0.15, 0.35)))
        if clearance(pts, [o], FOOTPRINT).min() < 0.15:
            continue
        if any(math.hypot(o.x - q.x, o.y - q.y) - o.radius - q.radius < 0.8 for q in obs):
            continue
        obs.append(o)
    wheel = int(rng.integers(0, 3))
    gamma, offset = np.ones(3), np.zeros(3)
    kind = rng.choice(["locked", "partial", "stuck"])
    if kind == "locked":
        gamma[wheel] = 0.0
    elif kind == "partial":
        gamma[wheel] = rng.uniform(0.2, 0.8)
    else:
        gamma[wheel] = 0.0
        offset[wheel] = rng.uniform(-3.0, 3.0)
    return wps, obs, gamma, offset, int(rng.integers(0, 200))


@pytest.mark.slow
def test_random_missions() -> None:
    """24 seeded random missions: every waypoint reached, no collision, no fallback."""
    s = NMPCSettings()
    mpc = controller(s)
    rng = np.random.default_rng(2024)
    for trial in range(24):
        wps, obs, gamma_f, offset_f, fault_step = _random_mission(rng)
        mpc.reset()
        mpc.set_obstacles(obs)
        x = np.zeros(3)
        ref = WaypointReference(wps, x, s)
        for k in range(1500):
            gamma = gamma_f if k >= fault_step else np.ones(3)
            offset = offset_f if k >= fault_step else np.zeros(3)
            r = ref.update(x)
            if ref.done:
                break
            u, info = mpc.make_step(x, r, gamma, offset)
            assert info.ok, f"trial {trial} step {k}: {info.status} {info.message}"
            x = step_exact(P, x, u, s.dt, gamma, offset)
            if obs:
                assert clearance(x, obs, FOOTPRINT).min() > 0.0, f"trial {trial} step {k}"
        assert ref.done, f"trial {trial}: {ref.reached}/{ref.n_waypoints} waypoints"
