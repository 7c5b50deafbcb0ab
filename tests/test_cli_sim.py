"""CLI: run, scenarios, scenario show, reproduce-paper."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from omnifault.cli import app

runner = CliRunner()


def test_scenarios_lists_builtins() -> None:
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0
    assert "paper-obstacles" in res.output and "double-fault" in res.output


def test_scenario_show_prints_yaml() -> None:
    res = runner.invoke(app, ["scenario", "show", "paper"])
    assert res.exit_code == 0
    assert "waypoints: [[2, 0], [4, 2], [2, 4], [0, 4], [0, 2]]" in res.output


def test_run_writes_files_and_summary(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", "fault-before-obstacle", "--out", str(tmp_path),
                              "--no-plots", "--seed", "2"])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["seed"] == 2 and m["status"] == "completed"
    assert "completed" in res.output


def test_run_fault_override(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", "healthy", "--out", str(tmp_path), "--no-plots",
                              "--fault", "2@3:locked"])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["faults"] == [{"wheel": 2, "time_s": 3.0, "kind": "locked", "until_s": None}]
    assert m["detection"]["wheel"] == 2


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["run", "no-such-scenario"], "no built-in scenario"),
        (["run", "paper", "--fault", "9@1"], "out of range"),
        (["run", "paper", "--fault", "x"], "WHEEL@TIME"),
        (["run", "paper", "--controller", "psychic"], "--controller must be one of"),
        (["run", "paper", "--format", "bmp"], "--format"),
        (["scenario", "show", "nope"], "no built-in scenario"),
    ],
)
def test_bad_input_is_a_clear_error(args: list[str], msg: str) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code != 0
    assert msg in res.output
    assert "Traceback" not in res.output


def test_invalid_scenario_file_names_the_field(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nwaypoints: [[1, 1]]\ndt: -1\n")
    res = runner.invoke(app, ["run", str(f)])
    assert res.exit_code != 0
    assert "dt" in res.output and "Traceback" not in res.output


def test_reproduce_paper_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import omnifault.paper as paper

    monkeypatch.setattr(paper, "PAPER_SCENARIOS", ("paper",))
    res = runner.invoke(app, ["reproduce-paper", "--out", str(tmp_path), "--no-plots"])
    assert res.exit_code == 0, res.output
    report = (tmp_path / "report.md").read_text()
    assert report.count("| paper |") == 12
    rows = json.loads((tmp_path / "summary.json").read_text())
    aware = [r for r in rows if r["controller"] == "fault-aware" and r["mode"] > 0]
    assert all(r["status"] == "completed" for r in aware)
    assert [r["detected_wheel"] for r in aware] == [1, 2, 3]
