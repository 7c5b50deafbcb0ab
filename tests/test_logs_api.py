"""The logger as a robot-side navigator uses it: plain records, no simulator, no ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _logs import read_with_rosbags

from omnifault.logs import TOPICS, RobotScene, RunLogger, StepBatch, StepRecord


def _scene() -> RobotScene:
    return RobotScene.build(np.radians([0, 120, 240]), body_radius=0.2, wheel_radius=0.05,
                            footprint_radius=0.25, dt=0.05, obstacles=[(1.0, 1.0, 0.2)],
                            waypoints=[(2, 0, 0.5), (2, 2, 0.0)],
                            hypotheses=["healthy", "wheel 1 locked"], name="robot-7")  # fmt: skip


def _record(k: int, plan: bool = True) -> StepRecord:
    x = np.array([0.1 * k, 0.0, 0.02 * k])
    return StepRecord(
        t=1_700_000_000.0 + 0.05 * k, x_hat=x, omega_cmd=np.full(3, float(k)),
        probabilities=np.array([0.9, 0.1]), status="converged", waypoint_index=min(k // 3, 1),
        plan=np.repeat(x[None], 4, axis=0) if plan else None,
    )  # fmt: skip


def test_records_without_ground_truth_give_the_robots_topics(tmp_path: Path) -> None:
    path = tmp_path / "robot.mcap"
    with RunLogger(_scene(), mcap=path, metadata={"robot": "7"}) as log:
        for k in range(5):
            log.log(_record(k, plan=k != 2))
        assert log.periods == 5
    msgs = read_with_rosbags(path)
    assert set(msgs) == set(TOPICS) - {"/ground_truth/odom", "/wheels/state"}
    assert all(len(m) == 5 for m in msgs.values())
    # epoch time stamps, nanoseconds exact
    assert msgs["/tf"][3][0] == round((1_700_000_000.0 + 0.15) * 1e9)
    odom = msgs["/odom"][4][1]
    assert odom.pose.pose.position.x == pytest.approx(0.4) and not odom.pose.covariance.any()
    assert [len(m.poses) for _, m in msgs["/plan"]] == [4, 4, 0, 4, 4]
    diag = msgs["/diagnostics"][0][1].status[0]
    assert diag.hardware_id == "omnifault" and diag.level == 0
    assert [kv.key for kv in diag.values][-2:] == ["p_healthy", "p_wheel_1_locked"]
    wp = next(m for m in msgs["/markers"][-1][1].markers if m.ns == "waypoints")
    assert [c.g > 0.7 for c in wp.colors] == [False, True]  # the second is tracked


def test_a_batch_is_the_records_one_by_one(tmp_path: Path) -> None:
    records = [_record(k) for k in range(4)]
    with RunLogger(_scene(), mcap=tmp_path / "a.mcap") as log:
        log.log_batch(StepBatch.from_records(records))
    with RunLogger(_scene(), mcap=tmp_path / "b.mcap") as log:
        for r in records:
            log.log(r)
    a, b = read_with_rosbags(tmp_path / "a.mcap"), read_with_rosbags(tmp_path / "b.mcap")
    assert {t: [x for x, _ in m] for t, m in a.items()} == {t: [x for x, _ in m]
                                                           for t, m in b.items()}  # fmt: skip
    assert str(a["/diagnostics"][-1][1]) == str(b["/diagnostics"][-1][1])


def test_bad_use_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="MCAP path, a live server or both"):
        RunLogger(_scene())
    log = RunLogger(_scene(), mcap=tmp_path / "c.mcap")
    log.log(_record(1))
    with pytest.raises(ValueError, match="must increase"):
        log.log(_record(1))
    log.close()
    with pytest.raises(RuntimeError, match="closed"):
        log.log(_record(2))
    with pytest.raises(ValueError, match="wheel_angles must hold >= 3"):
        RobotScene.build([0, 1], 0.2, 0.05, 0.25, 0.1)
    with pytest.raises(ValueError, match="footprint_radius must be a finite number > 0"):
        RobotScene.build([0, 1, 2], 0.2, 0.05, 0.0, 0.1)
