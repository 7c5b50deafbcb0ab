"""Figures and animation of a run, built from synthetic SimResult objects (headless, Agg)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import matplotlib.colors
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image, ImageSequence

from omnifault.model import (
    Fault,
    FaultSchedule,
    Obstacle,
    RobotParams,
    clearance,
    inverse_kinematics,
)
from omnifault.sim import DetectionMetrics, FaultRecord, Mission, MissionMetrics, SimResult
from omnifault.viz import (
    FrameRenderer,
    animate,
    frame_indices,
    plot_comparison,
    plot_mode_probabilities,
    plot_tracking,
    plot_trajectory,
    plot_wheel_speed_comparison,
    plot_wheel_speeds,
    save_comparison,
    save_figures,
)
from omnifault.viz._common import FAULT_COLOR, detection_event, fault_events, mode_runs
from omnifault.viz._robot import wheel_centers


@pytest.fixture(autouse=True, scope="module")
def _headless():
    # plot_* without ax create pyplot figures: keep them off-screen
    plt.switch_backend("Agg")


FIGURES = ("trajectory", "wheel_speeds", "mode_probabilities", "tracking")


def make_result(
    *,
    n_wheels: int = 3,
    duration: float = 40.0,
    dt: float = 0.1,
    fault_wheel: int | None = 3,
    fault_time: float = 10.0,
    detect_time: float | None = 12.0,
    obstacles: bool = True,
    controller: str = "fault-aware",
    horizon: int = 10,
    seed: int = 0,
) -> SimResult:
    """A square mission driven at 0.2 m/s, a locked wheel at ``fault_time``, one obstacle."""
    rng = np.random.default_rng(seed)
    params = RobotParams.regular(n_wheels)
    start = np.array([0.0, 0.0, 0.0])
    waypoints = np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
    corners = np.vstack([start[:2], waypoints])
    seg_len = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    K = int(round(duration / dt)) + 1
    t = np.arange(K) * dt
    s = np.minimum(0.2 * t, cum[-1] - 1e-9)
    seg = np.minimum(np.searchsorted(cum, s, side="right") - 1, len(seg_len) - 1)
    frac = (s - cum[seg]) / seg_len[seg]
    xy = corners[seg] + frac[:, None] * (corners[seg + 1] - corners[seg])
    xy = xy + 0.02 * np.column_stack([np.sin(0.7 * t), np.cos(0.5 * t) - 1.0])
    phi = 0.02 * t
    q = np.column_stack([xy, phi])
    qdot = np.gradient(q, dt, axis=0)
    omega_cmd = np.array([inverse_kinematics(params, q[k, 2], qdot[k]) for k in range(K)])
    omega_cmd += 0.05 * rng.standard_normal(omega_cmd.shape)
    gamma = np.ones((K, n_wheels))
    faults = []
    if fault_wheel is not None:
        faults = [Fault(wheel=fault_wheel, time=fault_time, kind="locked")]
        gamma[t >= fault_time - 1e-9, fault_wheel - 1] = 0.0
    omega_actual = gamma * omega_cmd

    H = n_wheels + 1
    hyps = ["healthy"] + [f"wheel {j} failed" for j in range(1, n_wheels + 1)]
    probs = np.full((K, H), 0.02)
    decided = np.zeros(K, dtype=np.int64)
    model_gamma = np.ones((K, n_wheels))
    if fault_wheel is not None:
        centre = fault_time + 0.5 * ((detect_time or fault_time + 4.0) - fault_time)
        rise = 1.0 / (1.0 + np.exp(-(t - centre) / 0.3))
        probs[:, fault_wheel] = 0.02 + 0.94 * rise
        probs[:, 0] = 0.02 + 0.94 * (1.0 - rise)
    else:
        probs[:, 0] = 1.0 - 0.02 * n_wheels
    probs /= probs.sum(axis=1, keepdims=True)
    if fault_wheel is not None and detect_time is not None:
        decided[t >= detect_time - 1e-9] = fault_wheel
        model_gamma[t >= detect_time - 1e-9, fault_wheel - 1] = 0.0

    obs = [Obstacle(2.6, 1.0, 0.2)] if obstacles else []
    fp = 0.25
    clear = clearance(q, obs, fp).min(axis=1) if obs else np.full(K, np.nan)
    # tracking error: distance to the polyline (small by construction)
    tracking = np.abs(0.02 * np.sin(0.7 * t)) + 0.005
    predicted = np.stack([q[np.minimum(np.arange(k, k + horizon + 1), K - 1)] for k in range(K)])
    waypoint_index = np.minimum(seg, len(waypoints) - 1).astype(np.int64)
    detected = detect_time is not None and fault_wheel is not None
    detection = DetectionMetrics(
        detected=detected,
        wheel=fault_wheel if detected else None,
        time_s=detect_time if detected else None,
        delay_s=(detect_time - fault_time) if detected and detect_time is not None else None,
        bound_s=6.0,
        kind="locked" if detected else None,
    )
    metrics = MissionMetrics(
        scenario="square", seed=seed, controller=controller, status="completed",
        completed=True, waypoints_reached=4, waypoints_total=4, time_to_goal_s=duration,
        tracking_rmse_m=float(np.sqrt(np.mean(tracking**2))),
        min_clearance_m=float(np.nanmin(clear)) if obs else None, collisions=0,
        faults=[FaultRecord(f.wheel, f.time, f.kind.value) for f in faults],
        detection=detection,
    )
    mission = Mission(
        name="square", params=params, dt=dt, steps=K, start=start, waypoints=waypoints,
        tolerance=0.1, obstacles=tuple(obs), footprint_radius=fp,
        faults=FaultSchedule(faults, n_wheels=n_wheels),
    )
    kinds = ["locked" if m > 0 else "" for m in decided]
    return SimResult(
        mission=mission,
        controller=controller,
        seed=seed,
        status="completed",
        t=t,
        q_true=q,
        q_est=q + 0.01 * rng.standard_normal(q.shape),
        omega_cmd=omega_cmd,
        omega_actual=omega_actual,
        probs=probs,
        hypotheses=hyps,
        decided_mode=decided,
        decided_kind=kinds,
        model_gamma=model_gamma,
        solve_ms=np.full(K, 5.0),
        solver_status=["converged"] * K,
        clearance=clear,
        tracking_error=tracking,
        predicted=predicted,
        reference=q,
        waypoint_index=waypoint_index,
        obstacles_considered=np.full(K, len(obs), dtype=np.int64),
        obstacles_dropped=np.zeros(K, dtype=np.int64),
        obstacle_forecast=np.full((K, 0, 0, 2), np.nan),
        q_end=q[-1].copy(),
        covariance=np.tile(np.eye(3) * 1e-4, (K, 1, 1)),
        metrics=metrics,
        scenario={"waypoint_tolerance": 0.1},
    )


@pytest.fixture(scope="module")
def result() -> SimResult:
    return make_result()


def _read_png(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _fraction_of_color(img: np.ndarray, color: str, tol: int = 30) -> float:
    target = np.round(np.array(to_rgb(color)) * 255)
    close = np.all(np.abs(img.astype(int) - target) <= tol, axis=-1)
    return float(close.mean())


# ---------------------------------------------------------------------------- figures


def test_save_figures_png_images_are_sensible(result, tmp_path):
    before = len(plt.get_fignums())
    paths = save_figures(result, tmp_path / "figs")
    assert [p.name for p in paths] == [f"{n}.png" for n in FIGURES]
    assert len(plt.get_fignums()) == before
    for p in paths:
        img = _read_png(p)
        h, w, _ = img.shape
        # 150 dpi figures several inches wide
        assert 900 <= w <= 2000 and 450 <= h <= 2000, (p.name, img.shape)
        assert img.std() > 10.0, p.name  # not blank
        assert 0.5 < (img > 245).all(axis=-1).mean() < 0.99, p.name  # white page with content
    traj = _read_png(paths[0])
    # the path is green before detection and wheel 3's colour after; red waypoint crosses
    assert _fraction_of_color(traj, "#2ca02c") > 1e-3
    assert _fraction_of_color(traj, "#9467bd") > 1e-3
    assert _fraction_of_color(traj, "#c0392b") > 1e-4


def test_save_figures_svg_and_pdf(result, tmp_path):
    svg = save_figures(result, tmp_path, fmt="svg")
    assert [p.name for p in svg] == [f"{n}.svg" for n in FIGURES]
    for p in svg:
        text = p.read_text()
        assert text.lstrip().startswith("<?xml") and "<svg" in text and len(text) > 10_000
    pdf = save_figures(result, tmp_path, fmt="pdf")
    for p in pdf:
        assert p.read_bytes()[:5] == b"%PDF-"


def test_svg_is_deterministic(result, tmp_path):
    a = save_figures(result, tmp_path / "a", fmt="svg")
    b = save_figures(result, tmp_path / "b", fmt="svg")
    for pa, pb in zip(a, b, strict=True):
        assert pa.read_bytes() == pb.read_bytes(), pa.name


@pytest.mark.parametrize("fmt", ["jpg", "PNG", "", None, ".png"])
def test_bad_format_refused(result, tmp_path, fmt):
    with pytest.raises(ValueError, match="fmt must be one of png, svg, pdf"):
        save_figures(result, tmp_path / "x", fmt=fmt)
    assert not (tmp_path / "x").exists()


def test_no_obstacles_four_wheels_no_fault(tmp_path):
    res = make_result(n_wheels=4, obstacles=False, fault_wheel=None, duration=12.0)
    paths = save_figures(res, tmp_path)
    assert all(p.stat().st_size > 5_000 for p in paths)
    axs = plot_tracking(res)
    try:
        texts = [t.get_text() for t in axs[1].texts]
        assert "no obstacles in this scenario" in texts
        # no clearance curve drawn from NaNs (only the waypoint-reached markers)
        assert [ln.get_label() for ln in axs[1].lines if not ln.get_label().startswith("_")] == []
        assert all(np.ptp(ln.get_xdata()) == 0 for ln in axs[1].lines)
    finally:
        plt.close(axs[0].figure)
    axs = plot_wheel_speeds(res)
    try:
        assert len(axs) == 4
        assert all(a.get_title(loc="left") == f"wheel {j + 1}" for j, a in enumerate(axs))
    finally:
        plt.close(axs[0].figure)


def test_trajectory_axes_content(result):
    ax = plot_trajectory(result)
    try:
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
        assert ax.get_aspect() == 1.0
        labels = ax.get_legend_handles_labels()[1]
        assert "path: healthy" in labels and "path: wheel 3 failed" in labels
        assert "fault: wheel 3 locked (10.0 s)" in labels
        assert "detected: wheel 3 (12.0 s)" in labels
        assert "obstacle + footprint (0.25 m)" in labels
        # waypoint numbers 1..4
        numbers = sorted(t.get_text() for t in ax.texts if t.get_text().isdigit())
        assert numbers == ["1", "2", "3", "4"]
        # the inflated outline has radius obstacle + footprint
        circles = [p for p in ax.patches if getattr(p, "get_linestyle", None) and
                   p.get_linestyle() == "--"]  # fmt: skip
        assert any(np.isclose(c.get_radius(), 0.2 + 0.25) for c in circles)
        # the mode-coloured path pieces together cover every step
        xs = np.concatenate([ln.get_xdata() for ln in ax.lines
                             if ln.get_label().startswith("path:") or
                             ln.get_label().startswith("_child")])  # fmt: skip
        assert np.isin(result.q_true[:, 0], xs).all()
        # the fault star sits where the robot was at 10 s
        star = [ln for ln in ax.lines if ln.get_label().startswith("fault:")][0]
        k = int(np.searchsorted(result.t, 10.0 - 1e-9))
        assert np.allclose([star.get_xdata()[0], star.get_ydata()[0]], result.q_true[k, :2])
    finally:
        plt.close(ax.figure)


def test_wheel_speed_panels_plot_the_data(result):
    axs = plot_wheel_speeds(result)
    try:
        assert len(axs) == 3
        for j, a in enumerate(axs):
            cmd, act = a.lines[0], a.lines[1]
            assert np.allclose(cmd.get_ydata(), result.omega_cmd[:, j])
            assert np.allclose(act.get_ydata(), result.omega_actual[:, j])
            vlines = [ln for ln in a.lines if np.ptp(ln.get_xdata()) == 0 and
                      len(ln.get_xdata()) == 2]  # fmt: skip
            assert sorted(float(v.get_xdata()[0]) for v in vlines) == [10.0, 12.0]
        assert "locked from 10.0 s" in axs[2].get_title(loc="left")
    finally:
        plt.close(axs[0].figure)


def test_plot_into_given_axes_and_bad_axes(result):
    fig, axs = plt.subplots(3, 1)
    try:
        out = plot_wheel_speeds(result, axs)
        assert list(out) == list(axs)
        with pytest.raises(ValueError, match="needs 3 Axes"):
            plot_wheel_speeds(result, axs[:2])
        with pytest.raises(ValueError, match="needs 2 Axes"):
            plot_tracking(result, axs)
        single = plot_tracking(result, axs[0])
        assert single is axs[0]
    finally:
        plt.close(fig)


def test_mode_probabilities_lines_match(result):
    ax = plot_mode_probabilities(result)
    try:
        named = [ln for ln in ax.lines if ln.get_label() in result.hypotheses]
        assert [ln.get_label() for ln in named] == result.hypotheses
        for h, ln in enumerate(named):
            assert np.allclose(ln.get_ydata(), result.probs[:, h])
        # same colour for "wheel 3 failed" as wheel 3 in the other figures
        assert matplotlib.colors.to_hex(named[3].get_color()) == "#9467bd"
        assert matplotlib.colors.to_hex(named[0].get_color()) == "#2ca02c"
    finally:
        plt.close(ax.figure)


def test_tracking_marks_min_clearance(result):
    axs = plot_tracking(result)
    try:
        labels = axs[1].get_legend_handles_labels()[1]
        k = int(np.nanargmin(result.clearance))
        assert f"min {result.clearance[k]:.3f} m at {result.t[k]:.1f} s" in labels
        assert any(ln.get_label().startswith("tracking error (RMSE") for ln in axs[0].lines)
    finally:
        plt.close(axs[0].figure)


def test_comparison_of_controllers(tmp_path):
    runs = [make_result(controller=c, duration=20.0) for c in ("fault-aware", "oracle", "unaware")]
    ax = plot_comparison(runs)
    try:
        labels = ax.get_legend().get_texts()
        texts = [t.get_text() for t in labels]
        assert texts[-3:] == ["fault onset", "detection", "end of run"]
        for c in ("fault-aware", "oracle", "unaware"):
            assert any(t.startswith(c) and "4/4 wp" in t for t in texts)
    finally:
        plt.close(ax.figure)
    axs = plot_wheel_speed_comparison(runs)
    try:
        assert len(axs) == 3
    finally:
        plt.close(axs[0].figure)
    before = len(plt.get_fignums())
    for name, ws in (("cmp.png", False), ("cmp_speeds.svg", True)):
        out = save_comparison(runs, tmp_path / "sub" / name, wheel_speeds=ws)
        assert out.exists() and out.stat().st_size > 10_000
    img = _read_png(tmp_path / "sub" / "cmp.png")
    assert img.std() > 10.0 and img.shape[1] >= 900
    assert len(plt.get_fignums()) == before
    with pytest.raises(ValueError, match=r"path must end in one of \.png, \.svg, \.pdf"):
        save_comparison(runs, tmp_path / "cmp.jpg")
    other = make_result(duration=20.0)
    other = replace(other, mission=replace(other.mission, waypoints=other.waypoints + 1.0))
    with pytest.raises(ValueError, match=r"results\[1\].*other waypoints"):
        plot_comparison([runs[0], other])
    with pytest.raises(ValueError, match="at least one"):
        plot_comparison([])


def test_malformed_result_refused(tmp_path):
    res = make_result(duration=5.0)
    res.omega_cmd = res.omega_cmd[:, :2]
    with pytest.raises(ValueError, match=r"SimResult\.omega_cmd must have shape \(51, 3\)"):
        save_figures(res, tmp_path)
    res = make_result(duration=5.0)
    res.q_true = res.q_true.copy()
    res.q_true[7, 1] = np.nan
    with pytest.raises(ValueError, match="q_true has non-finite values .* step 7"):
        plot_trajectory(res)
    res = make_result(duration=5.0)
    res.hypotheses = res.hypotheses[:2]
    with pytest.raises(ValueError, match="hypotheses has 2 labels but probs has 4 columns"):
        plot_mode_probabilities(res)


def test_events_and_runs():
    res = make_result(duration=20.0)
    (ev,) = fault_events(res)
    assert ev.time == 10.0 and ev.wheel == 3 and res.t[ev.step] == pytest.approx(10.0)
    det = detection_event(res)
    assert det is not None and det.wheel == 3 and res.t[det.step] == pytest.approx(12.0)
    # where detection does not apply (the oracle) the first non-healthy decided step is used
    res.metrics = res.metrics.replace(detection=DetectionMetrics(detected=None))
    det2 = detection_event(res)
    assert det2 is not None and det2.step == det.step
    res.metrics = res.metrics.replace(detection=DetectionMetrics(detected=False))
    assert detection_event(res) is None
    assert list(mode_runs(np.array([0, 0, 3, 3, 3, -1]))) == [(0, 2, 0), (2, 5, 3), (5, 6, -1)]


# ---------------------------------------------------------------------------- animation


def test_frame_indices():
    assert frame_indices(5, 300).tolist() == [0, 1, 2, 3, 4]
    idx = frame_indices(601, 300)
    assert len(idx) == 300 and idx[0] == 0 and idx[-1] == 600
    assert np.all(np.diff(idx) >= 1)
    assert frame_indices(10, 1).tolist() == [9]


def test_failed_wheel_highlighted_after_onset(result):
    r = FrameRenderer(result)
    k_before = int(np.searchsorted(result.t, 9.0))
    k_after = int(np.searchsorted(result.t, 11.0))
    assert r.wheel_colors(k_before) == ["#333333"] * 3
    assert r.wheel_colors(k_after) == ["#333333", "#333333", FAULT_COLOR]
    red = np.round(np.array(to_rgb(FAULT_COLOR)) * 255)
    for k, expect_red in ((k_before, False), (k_after, True)):
        frame = r.render(k)
        assert frame.shape == (r.height, r.width, 3) and frame.dtype == np.uint8
        assert matplotlib.colors.to_hex(r.robot.wheels[2].get_facecolor()) == (
            FAULT_COLOR if expect_red else "#333333"
        )
        rows_cols = r.wheel_pixels(k)
        for j, (row, col) in enumerate(rows_cols):
            pix = frame[row - 1 : row + 2, col - 1 : col + 2].reshape(-1, 3).astype(int)
            is_red = np.all(np.abs(pix - red) <= 25, axis=1).mean() > 0.5
            assert is_red == (expect_red and j == 2), (k, j, pix)
    # the wheels sit at the mounting angles around the body centre
    c = wheel_centers(result.params, result.q_true[k_after])
    d = c - result.q_true[k_after, :2]
    ang = np.arctan2(d[:, 1], d[:, 0]) - result.q_true[k_after, 2]
    assert np.allclose(np.cos(ang), np.cos(result.params.wheel_angles))
    assert np.allclose(np.linalg.norm(d, axis=1), result.params.body_radius)


def test_renderer_draws_path_so_far_and_horizon(result):
    r = FrameRenderer(result)
    k = 150
    r.update(k)
    # the path so far: every pose up to step k, none after, coloured by decided mode
    drawn = [ln for ln in r.path_lines if len(ln.get_xdata())]
    xy = np.vstack([ln.get_xydata() for ln in drawn])
    assert np.array_equal(np.unique(xy, axis=0), np.unique(result.q_true[: k + 1, :2], axis=0))
    assert [matplotlib.colors.to_hex(ln.get_color()) for ln in drawn] == ["#2ca02c", "#9467bd"]
    assert np.allclose(r.prediction.get_xydata(), result.predicted[k, :, :2])
    frames = [r.render(kk) for kk in (50, 50, 200)]
    assert np.array_equal(frames[0], frames[1])  # blitting restores the same background
    assert not np.array_equal(frames[0], frames[2])
    with pytest.raises(ValueError, match="step k must be in 0..400"):
        r.update(401)


def test_animation_legend_explains_every_marker(result):
    r = FrameRenderer(result)
    labels = [t.get_text() for leg in r.fig.legends for t in leg.get_texts()]
    for label in ("NMPC prediction", "failed wheel", "where the fault began",
                  "where it was detected"):  # fmt: skip
        assert label in labels, labels
    quiet = make_result(fault_wheel=None)
    labels = [t.get_text() for leg in FrameRenderer(quiet).fig.legends for t in leg.get_texts()]
    assert "where the fault began" not in labels


def test_animate_gif_frame_count_and_highlight(tmp_path, result):
    before = len(plt.get_fignums())
    paths = animate(result, tmp_path, fps=10, max_frames=40, mp4=False)
    assert paths == [tmp_path / "animation.gif"]
    assert len(plt.get_fignums()) == before
    idx = frame_indices(result.n_steps, 40)
    with Image.open(paths[0]) as im:
        assert im.size == (576, 640)
        frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
        assert im.info.get("duration") == 100
    assert len(frames) == len(idx) == 40
    # a frame after the onset shows wheel 3 in the highlight colour, one before does not
    r = FrameRenderer(result)
    red = np.round(np.array(to_rgb(FAULT_COLOR)) * 255)
    for f, k in ((3, idx[3]), (30, idx[30])):
        row, col = r.wheel_pixels(int(k))[2]
        pix = frames[f][row - 1 : row + 2, col - 1 : col + 2].reshape(-1, 3).astype(int)
        is_red = np.all(np.abs(pix - red) <= 25, axis=1).mean() > 0.5
        assert is_red == (result.t[k] >= 10.0), (f, k, pix)


def test_animate_mp4_when_ffmpeg_available(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    res = make_result(duration=3.0)
    paths = animate(res, tmp_path, fps=5)
    assert [p.name for p in paths] == ["animation.gif", "animation.mp4"]
    data = paths[1].read_bytes()
    assert len(data) > 1_000 and data[4:8] == b"ftyp"
    with Image.open(paths[0]) as im:
        assert im.n_frames == res.n_steps == 31


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fps": 0}, "fps must be an integer in 1..100"),
        ({"fps": 2.5}, "fps must be an integer in 1..100"),
        ({"max_frames": 0}, "max_frames must be an integer >= 1"),
        ({"max_frames": True}, "max_frames must be an integer >= 1"),
    ],
)
def test_animate_bad_arguments(tmp_path, result, kwargs, match):
    with pytest.raises(ValueError, match=match):
        animate(result, tmp_path / "a", **kwargs)
    assert not (tmp_path / "a").exists()


def test_delay_vs_bound_keeps_identical_points_of_two_controllers_visible():
    import pandas as pd

    from omnifault.viz.campaign import plot_delay_vs_bound

    rows = [
        {"controller": c, "status": "completed", "detection_delay_s": d, "detection_bound_s": b}
        for c in ("fault-aware", "unaware")
        for d, b in ((0.3, 0.2), (0.5, 0.4), (1.0, 0.9))
    ]
    ax = plot_delay_vs_bound(pd.DataFrame(rows))
    try:
        pts = [c for c in ax.collections if len(c.get_offsets())]
        assert len(pts) == 2
        np.testing.assert_array_equal(pts[0].get_offsets(), pts[1].get_offsets())
        # the second is hollow and larger, with another marker: both stay visible
        assert pts[1].get_facecolors().size == 0 or pts[1].get_facecolors()[0][3] == 0
        assert pts[1].get_sizes()[0] > pts[0].get_sizes()[0]
        assert not np.array_equal(pts[0].get_paths()[0].vertices, pts[1].get_paths()[0].vertices)
        assert [t.get_text() for t in ax.get_legend().get_texts()][:2] == [
            "fault-aware (3)", "unaware (3)"]
    finally:
        plt.close(ax.figure)
