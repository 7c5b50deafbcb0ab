"""run.mcap read back by two independent readers: every topic once per step, stamped with the
simulation time, and the content of trajectory.csv and metrics.json."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _logs import read_with_mcap, read_with_rosbags, short_mission, stamp_ns

from omnifault.logs import TOPICS
from omnifault.model import wrap_angle
from omnifault.sim import Mission, RunRecorder, Simulator, write_result
from omnifault.sim.recording import END_METADATA


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y**2 + q.z**2))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One short mission with obstacles and a fault: written during the run (observer) and
    after it (write_result); its trajectory.csv and metrics.json."""
    out = tmp_path_factory.mktemp("mcap")
    sc = short_mission(faults=[{"wheel": 2, "time": 3.0, "kind": "locked"}])
    sim = Simulator()
    res = sim.run(sc, observers=[RunRecorder(out / "observed.mcap", batch=40)])
    res.save(out)
    write_result(res, out / "run.mcap")
    df = pd.read_csv(out / "trajectory.csv", keep_default_na=False)
    metrics = json.loads((out / "metrics.json").read_text())
    return out, res, df, metrics


@pytest.fixture(scope="module")
def messages(run):
    out = run[0]
    return read_with_rosbags(out / "run.mcap")


def test_every_topic_once_per_step_at_increasing_simulation_times(run, messages) -> None:
    _, res, df, _ = run
    assert set(messages) == set(TOPICS)
    t_ns = np.round(df["t"].to_numpy() * 1e9).astype(np.int64)
    assert len(df) == res.n_steps > 100
    for topic, msgs in messages.items():
        times = np.array([t for t, _ in msgs])
        assert len(msgs) == len(df), topic
        assert np.all(np.diff(times) > 0), topic
        np.testing.assert_array_equal(times, t_ns, err_msg=topic)
        if hasattr(msgs[0][1], "header"):
            assert [stamp_ns(m.header) for _, m in msgs] == times.tolist(), topic


def test_odometry_tf_and_wheels_are_the_trajectory(run, messages) -> None:
    _, res, df, _ = run
    odom = [m for _, m in messages["/odom"]]
    true = [m for _, m in messages["/ground_truth/odom"]]
    for cols, msgs in ((("x_est", "y_est", "phi_est"), odom), (("x", "y", "phi"), true)):
        xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in msgs])
        yaw = np.array([_yaw(m.pose.pose.orientation) for m in msgs])
        np.testing.assert_allclose(xy, df[list(cols[:2])].to_numpy(), rtol=1e-8, atol=1e-12)
        # trajectory.csv keeps 9 significant digits
        np.testing.assert_allclose(wrap_angle(yaw - df[cols[2]].to_numpy()), 0.0, atol=1e-8)
    yaw = np.array([_yaw(m.pose.pose.orientation) for m in odom])
    np.testing.assert_allclose(wrap_angle(yaw - res.q_est[:, 2]), 0.0, atol=1e-12)
    assert {m.header.frame_id for m in odom + true} == {"map"}
    assert {m.child_frame_id for m in odom} == {"base_link"}
    cov = np.array([m.pose.covariance.reshape(6, 6) for m in odom])
    # the estimate's (x, y, phi) block sits at (x, y, yaw) of the 6x6; z, roll, pitch are zero
    np.testing.assert_array_equal(cov[:, [0, 1, 5]][:, :, [0, 1, 5]], res.covariance)
    assert np.all(cov[:, 2:5, :] == 0) and np.all(np.linalg.eigvalsh(res.covariance) > 0)
    tf = [m.transforms for _, m in messages["/tf"]]
    assert all(len(t) == 1 and t[0].header.frame_id == "map" and t[0].child_frame_id ==
               "base_link" for t in tf)  # fmt: skip
    np.testing.assert_allclose([t[0].transform.translation.x for t in tf], df["x_est"], rtol=1e-8)
    for topic, prefix in (("/wheels/command", "omega_cmd"), ("/wheels/state", "omega_actual")):
        js = [m for _, m in messages[topic]]
        assert all(list(m.name) == ["wheel_1", "wheel_2", "wheel_3"] for m in js)
        vel = np.array([m.velocity for m in js])
        want = df[[f"{prefix}_{j}" for j in (1, 2, 3)]].to_numpy()
        np.testing.assert_allclose(vel, want, rtol=1e-8, atol=1e-12)


def test_diagnostics_are_the_detector_of_the_trajectory_and_metrics(run, messages) -> None:
    _, res, df, metrics = run
    status = [m.status[0] for _, m in messages["/diagnostics"]]
    values = [{kv.key: kv.value for kv in s.values} for s in status]
    p_cols = [c for c in df.columns if c.startswith("p_")]
    assert p_cols and all(set(p_cols) <= set(v) for v in values)
    probs = np.array([[float(v[c]) for c in p_cols] for v in values])
    np.testing.assert_allclose(probs, df[p_cols].to_numpy(), rtol=0, atol=2e-9)
    mode = np.array([int(v["decided_mode"]) for v in values])
    np.testing.assert_array_equal(mode, df["decided_mode"])
    assert [v["kind"] for v in values] == df["decided_kind"].tolist()
    assert [v["planner_status"] for v in values] == df["solver_status"].tolist()
    levels = np.array([s.level for s in status])
    np.testing.assert_array_equal(levels, np.where(mode < 0, 2, np.where(mode > 0, 1, 0)))
    # the first WARN is the decision metrics.json scores
    det = metrics["detection"]
    first = int(np.flatnonzero(mode > 0)[0])
    assert det["detected"] and det["wheel"] == mode[first] == 2
    assert df["t"].iloc[first] == pytest.approx(det["time_s"], abs=1e-9)
    assert status[first].message == "wheel 2 locked" and values[first]["failed_wheels"] == "2"


def test_plan_and_markers(run, messages) -> None:
    _, res, df, _ = run
    dt = res.mission.dt
    for k, (_, path) in enumerate(messages["/plan"]):
        pred = res.predicted[k]
        assert len(path.poses) == len(pred)
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
        np.testing.assert_allclose(xy, pred[:, :2], rtol=1e-8, atol=1e-12)
        stamps = [stamp_ns(p.header) for p in path.poses]
        np.testing.assert_allclose(np.diff(stamps), dt * 1e9, atol=1)
    markers = [m.markers for _, m in messages["/markers"]]
    first, last = markers[0], markers[-1]
    obstacles = [m for m in first if m.ns == "obstacles"]
    assert len(obstacles) == len(res.obstacles) > 0
    for m, o in zip(obstacles, res.obstacles, strict=True):
        assert (m.pose.position.x, m.pose.position.y, m.scale.x) == pytest.approx(
            (o.x, o.y, 2 * o.radius))
    wp = next(m for m in first if m.ns == "waypoints")
    np.testing.assert_allclose([[p.x, p.y] for p in wp.points], res.waypoints[:, :2])
    red = [m.id for m in last if m.ns == "wheels" and m.color.r > 0.8 and m.color.g < 0.2]
    assert red == [2] and not [m for m in first if m.ns == "wheels" and m.color.r > 0.8]
    foot = next(m for m in first if m.ns == "footprint")
    assert foot.header.frame_id == "base_link" and foot.scale.x == pytest.approx(
        2 * res.footprint_radius)


def test_second_reader_decodes_from_the_schemas_in_the_file(run, messages) -> None:
    out, res, _, metrics = run
    decoded, meta = read_with_mcap(out / "run.mcap")
    assert {t: len(v) for t, v in decoded.items()} == {t: len(v) for t, v in messages.items()}
    a = [m.pose.pose.position.y for _, m in decoded["/odom"]]
    b = [m.pose.pose.position.y for _, m in messages["/odom"]]
    assert a == b
    assert decoded["/diagnostics"][-1][1].status[0].values[-1].value == \
        messages["/diagnostics"][-1][1].status[0].values[-1].value  # fmt: skip
    assert json.loads(meta[END_METADATA]["metrics"]) == metrics
    assert meta["omnifault"]["controller"] == "fault-aware"
    assert json.loads(meta["omnifault"]["hypotheses"]) == res.hypotheses


def test_the_observer_writes_the_same_messages_during_the_run(run) -> None:
    out, *_ = run
    during, meta = read_with_mcap(out / "observed.mcap")
    after, _ = read_with_mcap(out / "run.mcap")
    assert set(during) == set(after)
    for topic in TOPICS:
        assert [t for t, _ in during[topic]] == [t for t, _ in after[topic]], topic
    for (_, a), (_, b) in zip(during["/odom"], after["/odom"], strict=True):
        assert a.pose.covariance == b.pose.covariance
        assert a.twist.twist.angular.z == pytest.approx(b.twist.twist.angular.z, abs=1e-12)
    assert meta[END_METADATA]["steps"] == str(len(after["/tf"]))


def test_an_uncontrollable_run_logs_its_last_step_as_an_error(tmp_path: Path) -> None:
    sc = short_mission("double-fault", duration=30.0)
    res = Simulator().run(sc, observers=[RunRecorder(tmp_path / "run.mcap")])
    assert res.status == "uncontrollable"
    msgs = read_with_rosbags(tmp_path / "run.mcap")
    assert all(len(m) == res.n_steps for m in msgs.values())
    last = msgs["/diagnostics"][-1][1].status[0]
    assert last.level == 2
    assert last.message == "uncontrollable: a wheel failed besides wheel 3; stopped"
    values = {kv.key: kv.value for kv in last.values}
    assert values["decided_mode"] == "-1" and values["failed_wheels"] == "3"


def test_control_steps_carry_the_decided_filters_pose_covariance() -> None:
    sc = short_mission(duration=6.0, faults=[{"wheel": 2, "time": 2.0, "kind": "locked"}])
    sim = Simulator()
    ctrl = sim.make_controller("fault-aware", Mission.from_scenario(sc))
    seen: list[tuple[int, np.ndarray, np.ndarray]] = []

    class Check:
        def on_start(self, mission, hypotheses) -> None: ...

        def on_step(self, k, t, q, step, w) -> None:
            slot = ctrl.detector.output().decided_mode
            want = ctrl.detector.filter_state(slot)[1][:3, :3]
            seen.append((step.decided_mode, step.covariance, want))

        def on_end(self, status) -> None: ...

    res = sim.run(sc, controller=ctrl, observers=[Check()])
    assert {m for m, _, _ in seen} == {0, 2}
    for _, got, want in seen:
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(res.covariance, np.array([c for _, c, _ in seen]))
