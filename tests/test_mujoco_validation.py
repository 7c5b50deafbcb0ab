"""The MuJoCo plant's validation study (``benchmarks/mujoco_validation.py``) and its launcher
``omnifault validate-mujoco``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip("mujoco")

from omnifault.model import RobotParams  # noqa: E402
from omnifault.sim.mujoco_plant import MujocoSettings  # noqa: E402

P = RobotParams()


@pytest.fixture(scope="module")
def validation(benchmark_module) -> ModuleType:
    return benchmark_module("mujoco_validation")


@pytest.mark.parametrize(
    "xi", [(0.5, 0.0, 0.0), (0.0, 0.4, 0.0), (0.0, 0.0, 2.0), (0.4, 0.0, 1.0), (-0.2, 0.3, -1.5)]
)
def test_steady_state_matches_kinematics(validation, xi):
    omega = validation.twist_command(P, xi)
    row = validation.steady_state_row(P, "t", omega, MujocoSettings(), duration=1.5)
    assert row["error_pct"] < 3.0
    assert row["slip_pct"] < 1.5
    assert np.allclose(row["twist_ss"], xi, atol=0.02)
    assert 0.0 < row["settling_time_s"] < 0.6


def test_validation_report_passes_its_checks(validation):
    res = validation.validate_mujoco(twists=[("fwd", (0.4, 0.1, 0.0)), ("arc", (0.3, 0.0, 1.0))],
                                     duration=1.5, timing=False)
    s = res["summary"]
    assert s["steady_state_passed"], s
    assert s["faults_passed"], s["fault_checks"]
    kinds = [r["fault"] for r in res["faults"]]
    assert kinds == ["healthy", "locked", "free", "partial", "stuck"]
    free = next(r for r in res["faults"] if r["fault"] == "free")
    assert free["distance_from_locked_m"] > 0.05
    stuck = next(r for r in res["faults"] if r["fault"] == "stuck")
    assert stuck["wheel_speed_radps"] == pytest.approx(stuck["wheel_speed_model_radps"], rel=0.02)


def _omnifault(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "omnifault.cli", *args], capture_output=True,
                          text=True, timeout=300, check=False)


def test_cli_validate_mujoco_launches_the_script(tmp_path: Path):
    out = tmp_path / "v.json"
    res = _omnifault("validate-mujoco", "--no-timing", "--duration", "1.0", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "slip %" in res.stdout and "fault checks PASSED" in res.stdout
    data = json.loads(out.read_text())
    assert len(data["steady_state"]) == 8 and data["summary"]["faults_passed"]
    assert data["duration_s"] == 1.0 and "timing" not in data
    assert data["summary"]["max_slip_pct"] < 3.0
    bad = _omnifault("validate-mujoco", "--cone", "round", "--out", str(tmp_path / "bad.json"))
    assert bad.returncode == 2
    assert "cone" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.parametrize("args, word", [(["--duration", "0.5"], "duration"),
                                        (["--timestep", "0.05"], "timestep"),
                                        (["--noslip", "-1"], "noslip_iterations")])
def test_bad_settings_are_refused_by_name(validation, args, word, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]):
    assert validation.main([*args, "--out", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.parametrize("preset", ["mecanum4", "omni4-x"])
def test_validation_on_four_wheels_passes_its_checks(validation, preset):
    params = RobotParams.preset(preset)
    res = validation.validate_mujoco(params, twists=[("fwd", (0.4, 0.0, 0.0)),
                                                     ("spin", (0.0, 0.0, 2.0))],
                                     duration=1.5, timing=False)
    s = res["summary"]
    assert s["steady_state_passed"] and s["max_slip_pct"] < 1.0, s
    assert s["faults_passed"], s["fault_checks"]
    assert "free_matches_model" in s["fault_checks"]
    for row in res["steady_state"]:
        assert abs(row["speed_error_pct"]) < 1.5 and row["direction_error_deg"] < 0.5
        assert 0.0 < row["time_constant_s"] < 0.1
    assert len(res["params"]["wheels"]) == 4


def test_cli_validation_takes_a_preset(validation, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]):
    assert validation.main(["--preset", "bogus", "--out", str(tmp_path / "bad.json")]) == 2
    assert "preset" in capsys.readouterr().err
