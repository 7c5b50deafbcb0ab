"""What the README says about campaigns is what the code does: the example campaign file loads
and samples, every key and distribution is documented, the command-line table lists every
option, and ``omnifault campaigns`` lists the built-ins."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from omnifault.campaign import (
    DISTRIBUTIONS,
    CampaignSpec,
    describe_campaigns,
    list_campaigns,
    load_campaign,
)
from omnifault.cli import FIGURE_FORMATS, app
from omnifault.config import scenario_from_dict

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def section(title: str) -> str:
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


FILES = section("Campaign files")


def test_the_example_campaign_file_loads_and_samples(tmp_path):
    (block,) = re.findall(r"```yaml\n(.*?)```", FILES, flags=re.S)
    path = tmp_path / "example.yaml"
    path.write_text(block)
    c = load_campaign(path)
    assert c.name == "obstacles-and-faults" and c.spec.runs == 200
    assert c.base["duration"] == 50.0  # set
    paths = [p for p, _ in c.entries]
    assert paths[:4] == ["faults[0].wheel", "faults[0].time", "noise.pose_std",
                         "noise.wheel_std"]
    assert paths[-3:] == ["obstacles[0]", "obstacles[1]", "obstacles[2]"]  # obstacles[*]
    for run in range(5):
        s = c.sample(run)
        scenario_from_dict(s.scenario)
        assert 5.0 <= s.params["faults[0].time"] < 35.0


def test_every_key_and_distribution_is_documented():
    keys = {f.alias or name for name, f in CampaignSpec.model_fields.items()}
    table = FILES[FILES.index("| key | meaning |"):]
    for key in keys:
        assert f"`{key}`" in table, key
    for d in DISTRIBUTIONS:
        assert f"`{{{d}: [" in FILES, d
    assert "weights" in FILES and "`[*]`" in FILES and "max_redraws" in FILES


def test_every_builtin_campaign_is_listed_with_its_description():
    names = list_campaigns()
    descriptions = describe_campaigns()
    assert list(descriptions) == names and all(descriptions.values())
    for name in names:
        assert f"| `{name}` |" in FILES, name
    res = CliRunner().invoke(app, ["campaigns"])
    assert res.exit_code == 0
    lines = res.stdout.splitlines()
    assert len(lines) == len(names)
    for line, name in zip(lines, names, strict=True):
        assert line.split()[0] == name and descriptions[name] in line


@pytest.mark.parametrize("command", ["campaign", "report", "campaigns"])
def test_the_command_table_lists_every_option(command):
    rows = [ln for ln in section("Command line").splitlines()
            if re.match(rf"\| `omnifault {command}[ `]", ln)]
    assert len(rows) == 1, rows
    cmd = typer.main.get_command(app).commands[command]
    for param in cmd.params:
        long = [o for o in param.opts if o.startswith("--")]
        if long:
            assert long[0] in rows[0], (command, long[0])


def test_figure_formats_are_the_plots_formats():
    from omnifault.viz.plots import FORMATS

    assert FIGURE_FORMATS == FORMATS
