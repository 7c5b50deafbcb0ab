"""Any number of obstacles: the compiled slots are filled with the ones that matter."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from omnifault.control import NMPC, NMPCSettings, WaypointReference
from omnifault.control.obstacle_slots import (
    assign_slots,
    select_obstacles,
    top_speed_per_wheel_speed,
)
from omnifault.model import Obstacle, RobotParams, body_twist, clearance, mode_gamma, step_exact

P = RobotParams()
FOOTPRINT = 0.25


# --- choosing the obstacles ----------------------------------------------------------------------


@pytest.mark.parametrize("n_wheels", [3, 4, 5])
def test_top_speed_bounds_every_admissible_command(n_wheels: int) -> None:
    p = RobotParams.regular(n_wheels)
    v1 = top_speed_per_wheel_speed(p)
    rng = np.random.default_rng(n_wheels)
    omega = rng.uniform(-1.0, 1.0, size=(5000, n_wheels))
    omega[:50] = np.sign(omega[:50])  # some vertices of the box
    speeds = [float(np.hypot(*body_twist(p, w)[:2])) for w in omega]
    assert max(speeds) <= v1 * (1 + 1e-12)
    assert max(speeds) >= 0.97 * v1
    # three wheels: v = r (2/3) sum_i omega_i n_i with unit n_i summing to zero, so the
    # vertex (1, 1, -1) gives |v| = r (2/3) |n_0 + n_1 - n_2| = r (2/3) 2 = 4 r / 3
    if n_wheels == 3:
        assert v1 == pytest.approx(P.wheel_radius * 4.0 / 3.0, rel=1e-12)


def test_selection_keeps_the_obstacles_within_reach_nearest_first() -> None:
    centres = np.array([[1.0, 0.0], [0.0, 2.0], [9.0, 0.0], [-1.5, 0.0], [0.0, -3.0]])
    radii = np.full(5, 0.5)
    robot = np.zeros(2)
    # gaps: 0.5, 1.5, 8.5, 1.0, 2.5; reach 3 m: all but obstacle 2
    chosen, n_reach = select_obstacles(centres, radii, robot, 3.0, slots=8)
    assert chosen.tolist() == [0, 1, 3, 4] and n_reach == 4
    chosen, n_reach = select_obstacles(centres, radii, robot, 3.0, slots=2)
    assert chosen.tolist() == [0, 3] and n_reach == 4  # the two nearest the robot
    # with a previous plan heading to +y, the obstacles next to the plan win
    plan = np.column_stack([np.zeros(11), np.linspace(0.0, 2.0, 11)])
    chosen, _ = select_obstacles(centres, radii, robot, 3.0, slots=2, guide_xy=plan)
    assert chosen.tolist() == [0, 1]  # gaps to the plan: 0.5, 0.0 (vs 1.0 and 2.5)


def test_slots_stay_with_their_obstacles() -> None:
    ids = np.array([-1, -1, -1])
    ids = assign_slots(ids, np.array([3, 8]))
    assert ids.tolist() == [3, 8, -1]
    ids = assign_slots(ids, np.array([1, 8, 9]))  # 3 leaves, 8 stays in slot 1
    assert ids.tolist() == [1, 8, 9]
    ids = assign_slots(ids, np.array([9]))
    assert ids.tolist() == [-1, -1, 9]


# --- the controller -----------------------------------------------------------------------------


def test_obstacles_beyond_the_slots_are_reported() -> None:
    """Twelve obstacles around the robot, 1.0 to 1.55 m away, four slots: the four nearest
    considered, eight dropped."""
    mpc = NMPC(P, NMPCSettings(horizon=10, max_obstacles=4), FOOTPRINT)
    ring = [Obstacle((1 + 0.05 * i) * math.cos(a), (1 + 0.05 * i) * math.sin(a), 0.2)
            for i, a in enumerate(np.linspace(0, 2 * math.pi, 12, endpoint=False))]  # fmt: skip
    far = [Obstacle(50.0, 0.0, 0.2)]
    mpc.set_obstacles(far + ring)
    u, info = mpc.make_step(np.zeros(3), np.array([0.5, 0.0, 0.0]), mode_gamma(0))
    assert info.ok
    assert (info.obstacles_considered, info.obstacles_dropped) == (4, 8)
    assert "8 obstacles within reach left out: only 4 slots" in info.message
    b = mpc.backend.buffers
    assert b.obs_on.sum() == 4
    # the four nearest the robot (no plan yet): the first four of the ring
    assert (b.obs == b.obs[0]).all()  # static obstacles: the same slots at every stage
    assert sorted(b.obs[0, :, 0].round(6).tolist()) == sorted(
        [round(o.x, 6) for o in ring[:4]]
    )


def test_detour_side_memory_belongs_to_the_obstacle() -> None:
    """One slot, three obstacles: the first two far away, the third on the path. Its detour
    side is remembered at its own index (2), not at the slot's (0)."""
    mpc = NMPC(P, NMPCSettings(max_obstacles=1), FOOTPRINT)
    mpc.set_obstacles([Obstacle(40, 40, 0.3), Obstacle(-40, 40, 0.3), Obstacle(1.2, 0.02, 0.3)])
    x = np.zeros(3)
    ref = WaypointReference([[3.0, 0.0]], x, mpc.settings)
    sides = []
    for _ in range(30):
        u, info = mpc.make_step(x, ref.update(x), mode_gamma(0))
        assert info.ok and info.obstacles_considered == 1 and info.obstacles_dropped == 0
        sides.append(mpc._sides.copy())
        x = step_exact(P, x, u, mpc.dt)
    hit = [s for s in sides if s[2] != 0]
    assert hit, "the reference never met the obstacle on the path"
    assert all(s[0] == 0 and s[1] == 0 for s in sides)
    assert len({int(s[2]) for s in hit}) == 1  # one side, kept while in the way


def clutter(n: int, rng: np.random.Generator) -> list[Obstacle]:
    """``n`` random circles in a 16 m x 14 m room, none within 0.7 m of the corridor
    y = 0, 0 <= x <= 8 (so the inflated discs leave it free)."""
    out: list[Obstacle] = []
    while len(out) < n:
        x, y = rng.uniform(-4.0, 12.0), rng.uniform(-7.0, 7.0)
        r = rng.uniform(0.1, 0.3)
        d = math.hypot(x - min(max(x, 0.0), 8.0), y)  # distance to the corridor's axis
        if d - r >= 0.7:
            out.append(Obstacle(float(x), float(y), float(r)))
    return out


@pytest.mark.parametrize("n_obstacles", [100, 300])
def test_cluttered_room_closed_loop(n_obstacles: int) -> None:
    """Hundreds of obstacles, eight slots: the corridor is driven end to end without a
    collision, every step applies a fresh plan, and obstacles beyond the slots are dropped
    (and said so) where the room is dense."""
    rng = np.random.default_rng(n_obstacles)
    obstacles = clutter(n_obstacles, rng)
    s = NMPCSettings()
    mpc = NMPC(P, s, FOOTPRINT)
    mpc.set_obstacles(obstacles)
    x = np.zeros(3)
    ref = WaypointReference([[4.0, 0.0], [8.0, 0.0]], x, s)
    times, considered, dropped = [], [], []
    for k in range(500):
        gamma = mode_gamma(2 if k >= 100 else 0)  # a wheel locks half way
        r = ref.update(x)
        if ref.done:
            break
        t0 = time.perf_counter()
        u, info = mpc.make_step(x, r, gamma)
        times.append(time.perf_counter() - t0)
        assert info.ok, f"step {k}: {info.status} {info.message}"
        considered.append(info.obstacles_considered)
        dropped.append(info.obstacles_dropped)
        if info.obstacles_dropped:
            assert "left out" in info.message
        x = step_exact(P, x, u, s.dt, gamma)
        assert clearance(x, obstacles, FOOTPRINT).min() > 0.0, f"collision at step {k}"
    assert ref.done, f"{ref.reached}/{ref.n_waypoints} waypoints in {len(times)} steps"
    assert max(considered) == s.max_obstacles
    assert max(dropped) > 0
    t = np.array(times) * 1e3
    print(
        f"\n{n_obstacles} obstacles: {len(t)} steps, make_step median {np.median(t):.3f} ms, "
        f"p95 {np.percentile(t, 95):.3f} ms, max {t.max():.3f} ms; in slots up to "
        f"{max(considered)}, dropped up to {max(dropped)} (mean {np.mean(dropped):.1f})"
    )


@pytest.mark.parametrize("compiled", [False, True])
def test_evaluate_fills_the_slots_for_the_plan(compiled: bool) -> None:
    """Two slots, four obstacles (inflated radius 0.4 m): one out of reach, one 0.4 m ahead
    of the straight plan, one behind, one beside. The two nearest the plan take the slots:
    the violation of the one ahead is counted; compiled and CasADi evaluations agree."""
    s = NMPCSettings(horizon=10, max_obstacles=2)
    mpc = NMPC(P, s, FOOTPRINT)
    far, beside, ahead, behind = (Obstacle(30.0, 0.0, 0.1), Obstacle(0.0, -1.2, 0.1),
                                  Obstacle(0.4, 0.0, 0.1), Obstacle(-1.0, 0.0, 0.1))  # fmt: skip
    mpc.set_obstacles([far, beside, ahead, behind])
    v = 0.05  # m/s along body x
    omega = np.linalg.pinv(P.wheel_radius * P.S_body_pinv[:2]) @ np.array([v, 0.0])
    U = np.tile(omega, (s.horizon, 1))
    out = mpc.evaluate(np.zeros(3), U, np.zeros(3), mode_gamma(0), compiled=compiled)
    x_k = v * s.dt * np.arange(1, s.horizon + 1)  # the plan ends 0.35 m from the centre
    assert out["max_violation_m"] == pytest.approx(0.4 - (0.4 - x_k[-1]), abs=1e-6)
    other = mpc.evaluate(np.zeros(3), U, np.zeros(3), mode_gamma(0), compiled=not compiled)
    assert out["cost"] == pytest.approx(other["cost"], rel=1e-9)
    assert mpc.backend.buffers.obs_on.sum() == 0  # the controller's own slots untouched
