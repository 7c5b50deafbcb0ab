"""Every bad campaign file and every bad option of ``omnifault campaign`` / ``report`` is refused
with exit code 2 and one ``error:`` line naming the field, option or file, no traceback, and
nothing written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from omnifault.campaign import CampaignError, load_campaign
from omnifault.cli import app

BAD = Path(__file__).parent / "data" / "bad"

#: file in tests/data/bad -> words the one-line message must hold (the file's name always)
BAD_FILES = {
    "unknown-key.yaml": ["colour", "Extra inputs are not permitted"],
    "runs-zero.yaml": ["runs", "greater than or equal to 1"],
    "unknown-distribution.yaml": ["faults[0].time", "gaussian", "normal"],
    "missing-path.yaml": ["faults[2].time", "index 2 does not exist"],
    "not-yaml.yaml": ["not valid YAML", "line 3"],
    "not-utf8.yaml": ["not UTF-8", "0xe9", "line 3"],
    "top-level-list.yaml": ["must be a YAML mapping", "list"],
    "empty.yaml": ["is empty"],
    "alias-bomb.yaml": ["more than 2000000 values"],
    "scenario-missing.yaml": ["scenario", "nowhere.yaml", "does not exist"],
    "set-invalid.yaml": ["set", "duration", "greater than 0"],
    "jitter-widths.yaml": ["'start'", "2 half-width", "3 float"],
    "choice-out-of-range.yaml": ["faults[0].wheel", "choice value 4"],
    "weights-infinite.yaml": ["faults[0].wheel", "finite sum"],
    "dask-without-scheduler.yaml": ["executor is dask", "no scheduler address"],
}


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def assert_refused(res, words, out: Path | None = None) -> str:
    """Exit code 2, one ``error:`` line holding ``words``, no traceback, ``out`` not created."""
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    if out is not None:
        assert not out.exists(), sorted(p.name for p in out.iterdir())
    return lines[0]


def test_every_bad_file_has_a_case():
    assert sorted(p.name for p in BAD.iterdir()) == sorted(BAD_FILES)


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_campaign_file_refused(name, tmp_path):
    out = tmp_path / "out"
    res = invoke("campaign", str(BAD / name), "--out", str(out), "--no-progress", "--no-plots")
    assert_refused(res, [name, *BAD_FILES[name]], out)
    # the Python API raises the same one line
    if name != "dask-without-scheduler.yaml":  # refused when it is run, not when it loads
        with pytest.raises(CampaignError) as err:
            load_campaign(BAD / name)
        assert "\n" not in str(err.value) and name in str(err.value)


def test_a_directory_and_a_missing_file_are_named(tmp_path):
    (tmp_path / "dir.yaml").mkdir()
    res = invoke("campaign", str(tmp_path / "dir.yaml"), "--out", str(tmp_path / "o"))
    assert_refused(res, ["dir.yaml", "is a directory"], tmp_path / "o")
    res = invoke("campaign", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o"))
    assert_refused(res, ["none.yaml", "does not exist"], tmp_path / "o")
    res = invoke("campaign", "no-such-campaign", "--out", str(tmp_path / "o"))
    assert_refused(
        res, ["no-such-campaign", "built-ins: four-wheels, moving-obstacles, paper-faults"],
        tmp_path / "o",
    )


BAD_OPTIONS = [
    # (options after FILE --out DIR, words of the message)
    (["--workers", "-2"], ["workers", ">= 0", "-2"]),
    (["--workers", "abc"], ["--workers", "valid integer"]),
    (["--runs", "0"], ["runs", ">= 1", "0"]),
    (["--dask-local", "0"], ["dask_local", ">= 1"]),
    (["--connect-timeout", "-1"], ["connect_timeout_s", "> 0", "-1"]),
    (["--connect-timeout", "nan"], ["connect_timeout_s", "nan"]),
    (["--format", "bmp"], ["--format", "png, svg, pdf", "bmp"]),
    (["--scheduler", "localhost:8786"], ["scheduler", "tls://HOST:PORT", "localhost:8786"]),
    (["--workers", "2", "--dask-local", "2"], ["only one of workers, scheduler and "
                                              "dask_local", "got workers and dask_local"]),
    (["--workers", "0", "--scheduler", "tls://h:1"], ["only one of"]),
    (["--compare", "somewhere"], ["--compare DIR needs --replay RUN_ID"]),
    (["--replay", "1", "--workers", "2"], ["--replay", "--workers does not apply"]),
    (["--replay", "1", "--retry-errors"], ["--retry-errors does not apply"]),
    (["--replay", "1:smart"], ["'smart'", "not in this campaign"]),
    (["--replay", "x"], ["RUN or RUN:CONTROLLER", "'x'"]),
    (["--replay", "999"], ["run 999 does not exist", "0..499"]),
    (["--replay", "1", "--format", "tiff"], ["--format", "tiff"]),
    (["--wrkers", "2"], ["No such option: --wrkers", "--workers"]),
    (["--runs"], ["--runs", "requires an argument"]),
]


@pytest.mark.parametrize("options, words", BAD_OPTIONS,
                         ids=[" ".join(o) for o, _ in BAD_OPTIONS])
def test_bad_option_refused_before_anything_is_written(options, words, tmp_path):
    out = tmp_path / "out"
    res = invoke("campaign", "paper-faults", "--out", str(out), *options)
    assert_refused(res, words, out)


def test_an_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "taken"
    f.write_text("mine\n")
    res = invoke("campaign", "paper-faults", "--out", str(f), "--workers", "0")
    assert_refused(res, [str(f), "is a file, not a directory"])
    res = invoke("campaign", "paper-faults", "--out", str(f / "sub"), "--workers", "0")
    assert_refused(res, [str(f), "is a file"])
    assert f.read_text() == "mine\n"
    res = invoke("campaign", "paper-faults", "--out", "", "--workers", "0")
    assert_refused(res, ["--out", "must not be empty"])


def test_missing_arguments_are_one_line(tmp_path):
    assert_refused(invoke("campaign"), ["Missing argument 'FILE'"])
    assert_refused(invoke("campaign", "paper-faults"), ["Missing option '--out'"])
    assert_refused(invoke("report"), ["Missing argument 'DIR'"])


def test_report_refusals(tmp_path):
    assert_refused(invoke("report", str(tmp_path / "nothing")), ["nothing", "does not exist"])
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_refused(invoke("report", str(empty)), ["holds no results"])
    assert list(empty.iterdir()) == []
    (empty / "results.parquet").write_bytes(b"\xffnot parquet")
    assert_refused(invoke("report", str(empty), "--no-progress"),
                   ["results.parquet", "cannot be read"])
    (empty / "results.csv").write_text("a,b\n1,2\n")
    assert_refused(invoke("report", str(empty / "results.csv")),
                   ["results.csv", "not a campaign results table", "'run'"])
    assert_refused(invoke("report", str(empty), "--format", "gif"), ["--format", "gif"])
    assert sorted(p.name for p in empty.iterdir()) == ["results.csv", "results.parquet"]


def test_a_real_process_prints_one_line_and_no_traceback(tmp_path):
    """The installed command, as a user runs it (the in-process runner hides nothing)."""
    exe = str(Path(sys.executable).parent / "omnifault")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = tmp_path / "o"
    for args in (["campaign", str(BAD / "not-utf8.yaml"), "--out", str(out)],
                 ["campaign", "paper-faults", "--out", str(out), "--workers", "abc"]):
        r = subprocess.run([exe, *args], capture_output=True, text=True, env=env, timeout=120)
        assert r.returncode == 2 and r.stdout == ""
        assert len(r.stderr.splitlines()) == 1 and r.stderr.startswith("error: "), r.stderr
        assert not out.exists()
