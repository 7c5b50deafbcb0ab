"""Random mutations of a valid campaign file: the only outcomes are a valid run or a clean
refusal (``CampaignError`` / ``ScenarioError``, or exit code 2 with one ``error:`` line), never a
traceback. Fields are dropped, replaced by values of any type, paths and distributions made up,
and the YAML text itself cut, spliced and sprinkled with bytes."""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from omnifault.campaign import CampaignError, load_campaign, run_campaign
from omnifault.campaign.distributions import DISTRIBUTIONS
from omnifault.campaign.synthetic import synthetic_run
from omnifault.cli import app
from omnifault.config import ScenarioError

#: A valid campaign that runs in a few milliseconds per row (a 2 s mission).
VALID: dict[str, Any] = {
    "name": "fuzz",
    "description": "a tiny campaign to mutate",
    "scenario": "paper",
    "runs": 3,
    "seed": 3,
    "controllers": ["fault-aware", "oracle"],
    "set": {"duration": 2.0, "faults[0].time": 1.0},
    "vary": {
        "faults[0].wheel": {"choice": [1, 2, 3]},
        "faults[0].time": {"uniform": [0.5, 1.5]},
        "start": {"jitter": [0.1, 0.1, 0.2]},
        "noise.seed": {"randint": [0, 9]},
    },
    "max_redraws": 5,
}
KEYS = [*VALID, "executor", "scheduler", "workers", "store_paths", "path_points", "colour"]
PATHS = ["faults[0].wheel", "faults[0].time", "faults[0].kind", "faults[1].time", "start",
         "start[0]", "start[7]", "obstacles[*]", "obstacles[*].radius", "noise.pose_std",
         "noise.seed", "dt", "duration", "waypoints[0]", "waypoints[*][1]", "robot", "faults",
         "faults[*]", "controller.horizon", "a..b", "[0]", "noise.", "x[*]"]

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, 1, 2, 3, -1, 0.5, 1e308]),
    st.text(max_size=6), st.sampled_from(["paper", "tcp://h:1", "dask", "locked", "oracle"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=8)
distributions = st.one_of(
    st.builds(lambda k, p: {k: p}, st.sampled_from([*DISTRIBUTIONS, "gaussian"]),
              st.one_of(st.lists(st.one_of(st.integers(-5, 40), st.floats(-5, 40)), max_size=4),
                        values)),
    st.builds(lambda p, w: {"choice": p, "weights": w}, st.lists(values, min_size=1, max_size=3),
              st.lists(st.floats(allow_nan=True), max_size=3)),
    values,
)
#: Float fields of the paper scenario (after ``set``), for mutations that may well be valid.
FLOAT_PATHS = ["faults[0].time", "duration", "start[0]", "start[2]", "noise.wheel_std",
               "waypoint_tolerance", "dt", "obstacles[*].radius", "waypoints[1][0]"]
small = st.floats(-0.5, 3.0)
plausible = st.one_of(
    st.tuples(st.just("vary"), st.sampled_from(FLOAT_PATHS), st.one_of(
        st.builds(lambda a, b: {"uniform": sorted([a, b])}, small, small),
        st.builds(lambda a, b: {"normal": [a, abs(b)]}, small, small),
        st.builds(lambda a: {"jitter": abs(a)}, small),
        st.builds(lambda v: {"choice": v}, st.lists(small, min_size=1, max_size=3)))),
    st.tuples(st.just("set"), st.sampled_from(FLOAT_PATHS), small),
    st.tuples(st.just("top"), st.just("controllers"),
              st.lists(st.sampled_from(["fault-aware", "unaware", "oracle"]), min_size=1,
                       max_size=3, unique=True)),
    st.tuples(st.just("top"), st.sampled_from(["seed", "max_redraws", "path_points"]),
              st.integers(-2, 200)),
    st.tuples(st.just("top"), st.just("store_paths"), st.booleans()),
)
wild = st.one_of(
    st.tuples(st.just("drop"), st.sampled_from(KEYS)),
    st.tuples(st.just("top"), st.one_of(st.sampled_from(KEYS), st.text(max_size=5)), values),
    st.tuples(st.just("vary"), st.one_of(st.sampled_from(PATHS), st.text(max_size=8)),
              distributions),
    st.tuples(st.just("set"), st.one_of(st.sampled_from(PATHS), st.text(max_size=8)), values),
)
mutation = st.one_of(plausible, wild)
text_edit = st.tuples(st.sampled_from(["insert", "delete", "byte"]), st.integers(0, 400),
                      st.one_of(st.binary(min_size=1, max_size=6),
                                st.text(" :-[]{}#&*!|>'\"\n\t,x0", min_size=1,
                                        max_size=6).map(str.encode)))
#: Most files are edited as a mapping only; some have their bytes damaged too.
text_edits = st.one_of(st.just([]), st.just([]), st.lists(text_edit, min_size=1, max_size=2))


def mutate(mutations: list[tuple], edits: list[tuple]) -> bytes:
    """The campaign file after the mutations (on the mapping) and edits (on its bytes)."""
    data = copy.deepcopy(VALID)
    for m in mutations:
        if m[0] == "drop":
            data.pop(m[1], None)
        elif m[0] == "top":
            data[m[1]] = m[2]
        else:
            section = data.get(m[0]) if isinstance(data.get(m[0]), dict) else {}
            data[m[0]] = {**section, m[1]: m[2]}
    raw = yaml.safe_dump(data, allow_unicode=True).encode()
    for kind, pos, blob in edits:
        pos = min(pos, len(raw))
        if kind == "insert":
            raw = raw[:pos] + blob + raw[pos:]
        elif kind == "delete":
            raw = raw[:pos] + raw[pos + len(blob):]
        else:
            raw = raw[:pos] + blob[:1] + raw[pos + 1:]
    return raw


FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_the_unmutated_file_runs():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.yaml"
        path.write_bytes(mutate([], []))
        res = run_campaign(load_campaign(path), Path(tmp) / "out", runs=1, workers=0,
                           run_fn=synthetic_run, progress=False, figures=False)
        assert len(res.results) == 2 and (res.results["status"] != "error").all()


@FUZZ
@given(st.lists(mutation, max_size=4), text_edits)
def test_mutated_files_load_and_run_or_are_refused_cleanly(mutations, edits):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.yaml"
        path.write_bytes(mutate(mutations, edits))
        try:
            c = load_campaign(path)
            res = run_campaign(c, Path(tmp) / "out", runs=1, workers=0, run_fn=synthetic_run,
                               progress=False, figures=False)
        except (CampaignError, ScenarioError) as err:
            assert str(err) and "\n" not in str(err), repr(str(err))
            return
        assert len(res.results) == len(c.controllers) and res.new_rows == len(c.controllers)
        assert set(res.results["status"]) <= {"completed", "timeout", "uncontrollable",
                                              "collision", "error"}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(mutation, max_size=3), text_edits)
def test_mutated_files_through_the_command_line(mutations, edits):
    """The real closed loop, a 2 s mission, one run: exit 0 with the results, or exit 2 with one
    line and nothing written."""
    with tempfile.TemporaryDirectory() as tmp:
        path, out = Path(tmp) / "c.yaml", Path(tmp) / "out"
        path.write_bytes(mutate(mutations, edits))
        res = CliRunner().invoke(app, ["campaign", str(path), "--out", str(out), "--runs", "1",
                                       "--workers", "0", "--no-plots", "--no-progress"])
        assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
        assert "Traceback" not in res.stderr
        if res.exit_code == 0:
            assert (out / "results.parquet").is_file() and (out / "report.md").is_file()
        else:
            assert res.exit_code == 2, res.stderr
            lines = res.stderr.splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
            assert not out.exists()
