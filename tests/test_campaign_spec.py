"""Campaign files: paths, distributions, validation messages, seeds and sampling."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from omnifault.campaign import (
    CampaignError,
    PathError,
    campaign_from_dict,
    expand_path,
    get_path,
    list_campaigns,
    load_campaign,
    parse_path,
    set_path,
)
from omnifault.campaign.paths import format_path
from omnifault.config import load_scenario, scenario_from_dict

ISSUE_EXAMPLE = {
    "name": "paper-faults",
    "scenario": "paper",
    "runs": 500,
    "seed": 1,
    "controllers": ["fault-aware", "unaware", "oracle"],
    "vary": {
        "faults[0].wheel": {"choice": [1, 2, 3]},
        "faults[0].time": {"uniform": [5.0, 30.0]},
        "noise.pose_std": {"choice": [[0.01, 0.01, 0.01], [0.03, 0.03, 0.02]]},
        "start": {"jitter": [0.2, 0.2, 0.3]},
        "obstacles[*]": {"jitter": [0.2, 0.2, 0.0]},
    },
}


def _obstacle_campaign(**vary):
    return {
        "name": "obs", "scenario": "paper-obstacles", "runs": 40, "seed": 3,
        "controllers": ["fault-aware"], "vary": vary,
    }


# --- paths -------------------------------------------------------------------------------


@pytest.mark.parametrize("path, tokens", [
    ("faults[0].wheel", ["faults", 0, "wheel"]),
    ("noise.pose_std", ["noise", "pose_std"]),
    ("obstacles[*]", ["obstacles", None]),
    ("obstacles[*].radius", ["obstacles", None, "radius"]),
    ("waypoints[2][1]", ["waypoints", 2, 1]),
    ("start", ["start"]),
])
def test_parse_path_round_trip(path, tokens):
    assert parse_path(path) == tokens
    assert format_path(tokens) == path


@pytest.mark.parametrize("bad", [
    "", "faults[0]..wheel", "[0]", ".start", "faults[-1]", "faults[0]wheel", "faults[x]",
    "noise.", "a b",
])
def test_malformed_paths_refused(bad):
    with pytest.raises(PathError, match="path|field path"):
        parse_path(bad)


def test_expand_and_set_paths():
    base = load_scenario("paper-obstacles").model_dump(mode="json")
    assert expand_path("obstacles[*]", base) == ["obstacles[0]", "obstacles[1]", "obstacles[2]"]
    assert expand_path("obstacles[*].radius", base)[2] == "obstacles[2].radius"
    assert get_path(base, "waypoints[1][0]") == 4.0
    d = copy.deepcopy(base)
    set_path(d, "faults[0].wheel", 2)
    assert d["faults"][0]["wheel"] == 2 and base["faults"][0]["wheel"] == 3
    # an empty list matches nothing
    assert expand_path("obstacles[*]", load_scenario("paper").model_dump(mode="json")) == []


@pytest.mark.parametrize("path, needle", [
    ("noise.pose_sd", "no field 'pose_sd' (fields: dropout, latency_steps, obstacle_std, "
     "outlier_heading, outlier_position, outlier_prob, pose_std, seed, wheel_std)"),
    ("faults[1].wheel", "faults has 1 element(s), index 1 does not exist"),
    ("dt.x", "dt is a float value"),
    ("start.x", "start is a list"),
    ("noise[0]", "noise is a mapping, not a list"),
])
def test_nonexistent_paths_named(path, needle):
    base = load_scenario("paper").model_dump(mode="json")
    with pytest.raises(PathError) as e:
        expand_path(path, base)
    assert repr(path) in str(e.value) and needle in str(e.value)


# --- validation --------------------------------------------------------------------------


def test_issue_example_validates():
    c = campaign_from_dict(ISSUE_EXAMPLE)
    assert [p for p, _ in c.entries] == [
        "faults[0].wheel", "faults[0].time", "noise.pose_std", "start",
    ]  # paper has no obstacles: obstacles[*] matches nothing
    c2 = campaign_from_dict({**ISSUE_EXAMPLE, "scenario": "paper-obstacles"})
    assert [p for p, _ in c2.entries][-3:] == ["obstacles[0]", "obstacles[1]", "obstacles[2]"]


def test_builtin_campaigns_load():
    names = list_campaigns()
    assert {"paper-faults", "paper-obstacles-faults"} <= set(names)
    for n in names:
        c = load_campaign(n)
        assert c.spec.runs >= 1 and c.entries
        s = c.sample(0)
        assert s.scenario is not None
        scenario_from_dict(s.scenario)


def _with(**changes):
    d = copy.deepcopy(ISSUE_EXAMPLE)
    for k, v in changes.items():
        if v is _DROP:
            d.pop(k)
        else:
            d[k] = v
    return d


_DROP = object()


def _vary(path, dist):
    return _with(vary={path: dist})


INVALID = [
    # (campaign dict, words the message must contain)
    (_with(colour="red"), ["colour", "Extra inputs"]),
    (_with(runs=0), ["runs", "greater than or equal to 1"]),
    (_with(runs="many"), ["runs"]),
    (_with(runs=_DROP), ["runs", "Field required"]),
    (_with(name=""), ["name"]),
    (_with(scenario=_DROP), ["scenario", "Field required"]),
    (_with(seed=-1), ["seed"]),
    (_with(seed=1.5), ["seed"]),
    (_with(controllers=["fault-aware", "smart"]), ["controllers", "smart", "fault-aware"]),
    (_with(controllers=["oracle", "oracle"]), ["controllers", "twice"]),
    (_with(controllers=[]), ["controllers"]),
    (_with(executor="slurm"), ["executor", "local", "dask"]),
    (_with(scheduler="localhost:8786"), ["scheduler", "tcp://HOST:PORT"]),
    (_with(workers=0), ["workers"]),
    (_with(max_redraws=-1), ["max_redraws"]),
    (_with(path_points=1), ["path_points"]),
    (_with(store_paths="maybe"), ["store_paths"]),
    (_with(vary=[1, 2]), ["vary", "map field paths"]),
    (_with(set=[1]), ["set", "map field paths"]),
    (_with(scenario="no-such-scenario"), ["scenario", "no-such-scenario", "paper"]),
    (_with(scenario="missing/file.yaml"), ["scenario", "does not exist"]),
    (_vary("noise.pose_sd", {"uniform": [0.0, 1.0]}), ["noise.pose_sd", "pose_std"]),
    (_vary("faults[2].time", {"uniform": [0.0, 1.0]}), ["faults[2].time", "index 2"]),
    (_vary("faults[0].time", {"gaussian": [1.0, 2.0]}), ["faults[0].time", "gaussian", "choice"]),
    (_vary("faults[0].time", {"uniform": [1, 2], "normal": [0, 1]}),
     ["faults[0].time", "exactly one"]),
    (_vary("faults[0].time", {}), ["faults[0].time", "exactly one"]),
    (_vary("faults[0].time", 3.0), ["faults[0].time", "expected a mapping"]),
    (_vary("faults[0].time", {"uniform": [30.0, 5.0]}), ["faults[0].time", "low <= high"]),
    (_vary("faults[0].time", {"uniform": [5.0]}), ["faults[0].time", "[low, high]"]),
    (_vary("faults[0].time", {"uniform": [5.0, "x"]}), ["faults[0].time", "[low, high]"]),
    (_vary("faults[0].time", {"uniform": [5.0, math.inf]}), ["faults[0].time", "finite"]),
    (_vary("faults[0].wheel", {"uniform": [1.0, 3.0]}), ["faults[0].wheel", "randint or choice"]),
    (_vary("start", {"uniform": [0.0, 1.0]}), ["'start'", "jitter"]),
    (_vary("faults[0].time", {"normal": [10.0, -1.0]}), ["faults[0].time", "std >= 0"]),
    (_vary("faults[0].wheel", {"randint": [1.5, 3]}), ["faults[0].wheel", "integer bounds"]),
    (_vary("faults[0].wheel", {"randint": [3, 1]}), ["faults[0].wheel", "low <= high"]),
    (_vary("faults[0].wheel", {"randint": [1, 4]}), ["faults[0].wheel", "randint bound 4",
                                                    "out of range"]),
    (_vary("faults[0].time", {"randint": [1, 4]}), ["faults[0].time", "integer"]),
    (_vary("start", {"jitter": [0.2, -0.1, 0.0]}), ["'start'", ">= 0"]),
    (_vary("start", {"jitter": [0.2, 0.2]}), ["'start'", "2 half-width", "3 float"]),
    (_vary("start", {"jitter": "wide"}), ["'start'", "number or a list"]),
    (_vary("faults[0].kind", {"jitter": 0.1}), ["faults[0].kind", "float values"]),
    (_vary("faults[0].wheel", {"choice": []}), ["faults[0].wheel", "non-empty list"]),
    (_vary("faults[0].wheel", {"choice": [1, 2], "weights": [1.0]}), ["faults[0].wheel",
                                                                     "weights"]),
    (_vary("faults[0].wheel", {"choice": [1, 2], "weights": [-1.0, 2.0]}),
     ["faults[0].wheel", "weights"]),
    (_vary("faults[0].wheel", {"uniform": [1, 2], "weights": [1.0]}), ["weights only"]),
    (_vary("faults[0].wheel", {"choice": [1, 2, 4]}), ["faults[0].wheel", "choice value 4",
                                                      "out of range"]),
    (_vary("faults[0].kind", {"choice": ["locked", "melted"]}), ["faults[0].kind", "melted"]),
    (_vary("noise.pose_std", {"choice": [[0.01, 0.01]]}), ["noise.pose_std", "pose_std"]),
    (_with(set={"duraton": 3.0}), ["set", "duraton", "duration"]),
    (_with(set={"dt": -1.0}), ["set", "dt"]),
]


@pytest.mark.parametrize("data, words", INVALID, ids=[str(i) for i in range(len(INVALID))])
def test_invalid_campaign_fields_refused(data, words):
    with pytest.raises(CampaignError) as e:
        campaign_from_dict(data)
    msg = str(e.value)
    for w in words:
        assert w in msg, f"{w!r} not in message: {msg}"


def test_invalid_file_and_yaml(tmp_path):
    with pytest.raises(CampaignError, match="does not exist"):
        load_campaign(tmp_path / "nope.yaml")
    with pytest.raises(CampaignError, match="no built-in campaign"):
        load_campaign("no-such-campaign")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(CampaignError, match="not valid YAML"):
        load_campaign(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(CampaignError, match="mapping"):
        load_campaign(lst)


def test_relative_scenario_path_is_relative_to_the_campaign_file(tmp_path):
    sub = tmp_path / "studies"
    sub.mkdir()
    short = load_scenario("paper").model_dump(mode="json")
    short.update(name="short", duration=5.0)
    short["faults"][0]["time"] = 1.5  # a fault must come before the end of the mission
    (sub / "short.yaml").write_text(scenario_from_dict(short).to_yaml())
    (sub / "c.yaml").write_text(
        "name: rel\nscenario: short.yaml\nruns: 2\nvary:\n  faults[0].time: {uniform: [1, 2]}\n"
    )
    c = load_campaign(sub / "c.yaml")
    assert c.base["name"] == "short" and c.base["duration"] == 5.0


# --- seeds and sampling ------------------------------------------------------------------


def test_run_seeds_follow_seedsequence_spawn():
    c = campaign_from_dict(_with(runs=7, seed=11))
    children = np.random.SeedSequence(11).spawn(7)
    for i in (0, 3, 6):
        sample_ss, sim_seed = c.run_seeds(i)
        ref_sample, ref_sim = children[i].spawn(2)
        assert sample_ss.spawn_key == ref_sample.spawn_key == (i, 0)
        assert np.array_equal(sample_ss.generate_state(4), ref_sample.generate_state(4))
        assert sim_seed == int(ref_sim.generate_state(1, np.uint32)[0])
    with pytest.raises(CampaignError, match="run 7 does not exist"):
        c.run_seeds(7)


def test_more_runs_keep_earlier_samples():
    c = campaign_from_dict(_with(runs=5))
    big = c.with_runs(50)
    for i in range(5):
        a, b = c.sample(i), big.sample(i)
        assert (a.seed, a.params, a.scenario) == (b.seed, b.params, b.scenario)
    assert c.fingerprint() == big.fingerprint()
    assert len({big.sample(i).seed for i in range(50)}) == 50


def test_sampled_values_follow_their_distributions():
    c = campaign_from_dict({**ISSUE_EXAMPLE, "scenario": "paper-obstacles", "runs": 200})
    base = c.base
    wheels, times = set(), []
    for i in range(200):
        s = c.sample(i)
        sc = scenario_from_dict(s.scenario)  # every sample validates
        wheels.add(sc.faults[0].wheel)
        times.append(sc.faults[0].time)
        assert s.scenario["noise"]["pose_std"] in ISSUE_EXAMPLE["vary"]["noise.pose_std"]["choice"]
        for k, a in enumerate((0.2, 0.2, 0.3)):
            assert abs(s.scenario["start"][k] - base["start"][k]) <= a
        for j, o in enumerate(s.scenario["obstacles"]):
            b = base["obstacles"][j]
            assert abs(o["x"] - b["x"]) <= 0.2 and abs(o["y"] - b["y"]) <= 0.2
            assert o["radius"] == b["radius"]  # half-width 0
        assert s.params["faults[0].time"] == s.scenario["faults"][0]["time"]
        # the other fields are the base scenario's
        assert s.scenario["waypoints"] == base["waypoints"]
        assert s.scenario["faults"][0]["kind"] == "locked"
    assert wheels == {1, 2, 3}
    assert 5.0 <= min(times) < 7.0 and 28.0 < max(times) <= 30.0
    # [*] draws each element independently
    s = c.sample(0)
    dx = [o["x"] - b["x"] for o, b in zip(s.scenario["obstacles"], base["obstacles"],
                                          strict=True)]
    assert len(set(dx)) == 3


def test_randint_normal_and_weights():
    c = campaign_from_dict({
        "name": "x", "scenario": "paper", "runs": 300, "seed": 5,
        "vary": {
            "faults[0].wheel": {"randint": [1, 2]},
            "faults[0].time": {"normal": [20.0, 2.0]},
            "noise.seed": {"choice": [7, 8], "weights": [0.0, 1.0]},
        },
    })
    samples = [c.sample(i) for i in range(300)]
    assert {s.params["faults[0].wheel"] for s in samples} == {1, 2}
    t = np.array([s.params["faults[0].time"] for s in samples])
    assert abs(t.mean() - 20.0) < 0.5 and 1.6 < t.std() < 2.4
    assert {s.params["noise.seed"] for s in samples} == {8}


def test_invalid_draws_are_redrawn_from_the_run_stream():
    # an obstacle 0.6 m from the start: a start jittered by up to 0.3 m in x can land inside
    # (clearance radius 0.1 + footprint 0.25 = 0.35 m)
    data = {
        "name": "redraw", "scenario": "paper", "runs": 60, "seed": 9,
        "set": {"obstacles": [{"x": 0.6, "y": 0.0, "radius": 0.1}]},
        "vary": {"start": {"jitter": [0.3, 0.05, 0.0]}},
    }
    c = campaign_from_dict(data)
    samples = [c.sample(i) for i in range(60)]
    redraws = [s.redraws for s in samples]
    assert sum(redraws) > 0 and min(redraws) == 0
    for s in samples:
        x, y = s.scenario["start"][:2]
        assert math.hypot(x - 0.6, y) >= 0.35
    # reproducible: the same run gives the same redraws and values
    again = campaign_from_dict(data)
    assert [again.sample(i).params for i in range(60)] == [s.params for s in samples]


def test_hopeless_sampling_reports_the_error():
    data = {
        "name": "hopeless", "scenario": "paper", "runs": 3, "seed": 9, "max_redraws": 4,
        "set": {"obstacles": [{"x": 0.7, "y": 0.0, "radius": 0.1}]},
        # every draw is within 0.1 m of (0.6, 0): inside the 0.35 m keep-out
        "vary": {"start": {"jitter": [0.0, 0.0, 0.1]}, "start[0]": {"uniform": [0.55, 0.65]}},
    }
    c = campaign_from_dict(data)
    s = c.sample(1)
    assert s.scenario is None and s.redraws == 4
    assert "no valid scenario in 5 draws" in s.error and "obstacles[0]" in s.error
