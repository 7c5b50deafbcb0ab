"""Campaign directories: nothing lost, nothing mixed.

Damaged journal lines are skipped by line number (every valid row around them kept, the
skipped lines reported once in the outcome, on stderr and in the report); a damaged
``campaign.json`` is rebuilt only beside this campaign's own rows and never lets another
campaign in; refused arguments write nothing; the progress counts include resumed rows; local
workers exit quietly when the driver is killed; a replay is never compared with another
campaign's directory.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from synthetic_campaign import Interrupt, campaign, start_in_a_process, wait_for_rows
from synthetic_campaign import run as run_synthetic
from typer.testing import CliRunner

import omnifault.campaign.worker as worker_module
from omnifault.campaign import (
    CampaignError,
    CampaignWarning,
    compare_results,
    read_results,
    replay,
)
from omnifault.campaign.journal import JOURNAL, Journal, parse_line
from omnifault.campaign.synthetic import synthetic_run
from omnifault.cli import app


def run(c, out, **kw):
    return run_synthetic(c, out, **{"workers": 0, **kw})


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    return out, run(campaign(), out)


def copy_of(reference, tmp_path, name="c"):
    out = tmp_path / name
    shutil.copytree(reference[0], out)
    return out


def snapshot(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}


# --- journal lines -------------------------------------------------------------------------


GOOD = {"run": 1, "controller": "oracle", "status": "completed", "seed": 7}


DAMAGED = [
    (b'{"foo": 1}', "not a campaign record (no 'run')"),
    (b"[1, 2, 3]", "JSON list, not a campaign record"),
    (b'"text"', "JSON str, not a campaign record"),
    (b"null", "JSON NoneType, not a campaign record"),
    (b'{"run": 1, "controller": "ora\xffcle"}', "not UTF-8 (byte 0xff at column 30)"),
    (b'{"run": 1, "contr', "not JSON (Unterminated string"),
    (b"[" * 100_000, "not JSON"),
    (json.dumps({**GOOD, "run": -1}).encode(), "'run' is -1, not an integer >= 0"),
    (json.dumps({**GOOD, "run": True}).encode(), "'run' is True, not an integer >= 0"),
    (json.dumps({**GOOD, "controller": 3}).encode(), "'controller' is 3"),
    (json.dumps({**GOOD, "metrics": [1]}).encode(), "'metrics' is [1], not a mapping"),
    (json.dumps({**GOOD, "params": "x"}).encode(), "'params' is 'x', not a mapping"),
    (json.dumps({**GOOD, "fingerprint": 5}).encode(), "'fingerprint' is 5, not a string"),
]


@pytest.mark.parametrize("line, reason", DAMAGED, ids=[str(i) for i in range(len(DAMAGED))])
def test_a_damaged_line_is_named_not_raised(line, reason):
    rec, why = parse_line(line)
    assert rec is None and reason in why, why
    assert parse_line(json.dumps(GOOD).encode()) == (GOOD, None)


def test_mid_file_damage_keeps_every_later_row(reference, tmp_path):
    ref_dir, ref = reference
    out = copy_of(reference, tmp_path)
    lines = (out / JOURNAL).read_bytes().split(b"\n")
    assert len(lines) == 17 and lines[-1] == b""
    lines[4] = lines[4][:40] + b"\xff" + lines[4][41:]  # row 5 damaged in place
    lines.insert(9, b'{"foo": 1}')  # valid JSON of the wrong shape
    lines.insert(12, b"[1, 2, 3]")
    damaged = b"\n".join(lines)
    (out / JOURNAL).write_bytes(damaged)
    contents = Journal(out / JOURNAL).read()
    assert [(s.line, s.reason.split(" (")[0]) for s in contents.skipped] == [
        (5, "not UTF-8"), (10, "not a campaign record"), (13, "JSON list, not a campaign record")]
    assert len(contents.records) == 15  # every valid row, before and after the damage
    with pytest.warns(CampaignWarning, match=r"journal.jsonl: skipped 3 damaged lines: line 5 "
                                             r"\(not UTF-8 .*line 10 .*line 13 .*run again"):
        res = run(campaign(), out)
    assert (res.resumed_rows, res.new_rows) == (15, 1)
    assert [s.line for s in res.skipped_lines] == [5, 10, 13] and len(res.warnings) == 1
    assert compare_results(res.results, ref.results) == []
    # nothing of the file is lost: the damaged lines stay, the re-run row is appended
    assert (out / JOURNAL).read_bytes().startswith(damaged)
    summary = json.loads((out / "summary.json").read_text())
    assert [s["line"] for s in summary["journal_skipped_lines"]] == [5, 10, 13]
    report = (out / "report.md").read_text()
    assert "3 damaged line(s) of `journal.jsonl` were skipped**: line 5 (not UTF-8" in report
    # the report command says so too, once, on stderr
    res = CliRunner().invoke(app, ["report", str(out), "--no-plots", "--no-progress"])
    assert res.exit_code == 0, res.stderr
    warning = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warning) == 1 and "line 5 (not UTF-8" in warning[0] and "line 13" in warning[0]
    assert "line 5 (not UTF-8" in (out / "report.md").read_text()


def test_a_journal_only_directory_reads_without_changing_it(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    for name in ("results.parquet", "results.csv"):
        (out / name).unlink()
    with open(out / JOURNAL, "ab") as fh:
        fh.write(b'{"run": 7, "contr')  # a torn last line
    before = (out / JOURNAL).read_bytes()
    assert compare_results(read_results(out), reference[1].results) == []
    assert (out / JOURNAL).read_bytes() == before  # reading repairs nothing


def test_a_last_record_without_its_newline_is_kept(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    data = (out / JOURNAL).read_bytes()
    (out / JOURNAL).write_bytes(data[:-1])  # the newline of row 16 lost
    res = run(campaign(), out)
    assert (res.resumed_rows, res.new_rows) == (16, 0) and res.warnings == []
    assert (out / JOURNAL).read_bytes() == data


def test_an_unreadable_results_file_falls_back_to_the_next(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    (out / "results.parquet").write_bytes(b"garbage")
    with pytest.warns(CampaignWarning, match="results.parquet' cannot be read.*read results.csv"):
        df = read_results(out)
    assert len(df) == 16


# --- the directory's identity --------------------------------------------------------------


def test_garbage_campaign_json_with_this_campaigns_rows_is_rebuilt(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    (out / "campaign.json").write_text("}} not json at all")
    with pytest.warns(CampaignWarning, match=r"campaign.json was not JSON; rebuilt it for "
                                             r"campaign 'synthetic': all 16 rows of "
                                             r"journal.jsonl carry this campaign's fingerprint"):
        res = run(campaign(), out)
    assert (res.resumed_rows, res.new_rows) == (16, 0)
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["fingerprint"] == campaign().fingerprint()
    assert compare_results(res.results, reference[1].results) == []
    # so is a missing one
    (out / "campaign.json").unlink()
    with pytest.warns(CampaignWarning, match="campaign.json was missing; rebuilt it"):
        run(campaign(), out)


@pytest.mark.parametrize("meta", [b"}} garbage", b"\xff\xfe", b"[1, 2]", b'{"name": "x"}', None])
def test_a_damaged_campaign_json_does_not_let_another_campaign_in(reference, tmp_path, meta):
    out = copy_of(reference, tmp_path)
    if meta is None:
        (out / "campaign.json").unlink()
    else:
        (out / "campaign.json").write_bytes(meta)
    before = snapshot(out)
    fp = campaign().fingerprint()
    other = campaign(name="other-study")
    with pytest.raises(CampaignError) as err:
        run(other, out)
    msg = str(err.value)
    assert f"{out} holds campaign 'synthetic' (fingerprint {fp}), not 'other-study' " \
           f"(fingerprint {other.fingerprint()})" in msg and "16 rows in journal.jsonl" in msg
    with pytest.raises(CampaignError, match="holds another version of campaign 'synthetic'"):
        run(campaign(seed=5), out)
    assert snapshot(out) == before  # nothing written, nothing mixed
    # and the command line says it in one line, exit code 2
    res = CliRunner().invoke(app, ["campaign", str(_file(tmp_path, other)), "--out", str(out),
                                   "--workers", "0", "--no-progress"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "holds campaign 'synthetic'" in res.stderr and "not 'other-study'" in res.stderr
    assert snapshot(out) == before


def _file(tmp_path: Path, c) -> Path:
    path = tmp_path / f"{c.name}.yaml"
    path.write_text(json.dumps(c.spec.to_file_dict()))  # JSON is YAML
    return path


def test_the_journal_wins_over_a_copied_campaign_json(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    other = campaign(name="other-study")
    elsewhere = tmp_path / "other"
    run(other, elsewhere, runs=1)
    shutil.copy(elsewhere / "campaign.json", out / "campaign.json")  # the other one's
    with pytest.raises(CampaignError, match="holds campaign 'synthetic'.*not 'other-study'"):
        run(other, out)


def test_a_journal_mixing_campaigns_is_refused(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    other = tmp_path / "other"
    run(campaign(name="other-study"), other, runs=1)
    with open(out / JOURNAL, "ab") as fh:
        fh.write((other / JOURNAL).read_bytes())
    with pytest.raises(CampaignError, match="mixes rows of 2 campaigns: 'synthetic'"):
        run(campaign(), out)


def test_rows_of_an_older_version_need_their_campaign_json(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    rows = [json.loads(line) for line in (out / JOURNAL).read_text().splitlines()]
    for r in rows:
        del r["fingerprint"]  # as written before records carried it
    (out / JOURNAL).write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = run(campaign(), out)  # campaign.json intact: resumes
    assert (res.resumed_rows, res.new_rows) == (16, 0)
    with pytest.raises(CampaignError, match="holds campaign 'synthetic' .*not 'other-study'"):
        run(campaign(name="other-study"), out)
    (out / "campaign.json").write_text("garbage")
    with pytest.raises(CampaignError, match="holds campaign 'synthetic', not 'other-study'"):
        run(campaign(name="other-study"), out)  # the rows' names still tell them apart
    with pytest.raises(CampaignError, match=r"campaign.json is not JSON and the 16 rows of "
                                            r"journal.jsonl do not record their campaign"):
        run(campaign(), out)


@pytest.mark.parametrize("kw, msg", [
    ({"workers": -2}, "workers must be an integer >= 0, got -2"),
    ({"workers": 2, "dask_local": 1}, "only one of"),
    ({"dask_local": 0}, "dask_local must be an integer >= 1"),
    ({"scheduler": "nowhere"}, "scheduler must be an address"),
    ({"connect_timeout_s": 0}, "connect_timeout_s must be a number of seconds > 0"),
    ({"checkpoint_s": -1}, "checkpoint_s must be a number of seconds >= 0"),
    ({"runs": 0}, "runs must be an integer >= 1"),
    ({"fmt": "bmp", "figures": True}, "figure format"),
])
def test_refused_arguments_write_nothing(reference, tmp_path, kw, msg):
    new = tmp_path / "new"
    kw = {"workers": None, **kw}
    with pytest.raises(CampaignError, match=msg):
        run(campaign(), new, **kw)
    assert not new.exists()
    out = copy_of(reference, tmp_path)
    before = snapshot(out)
    with pytest.raises(CampaignError, match=msg):
        run(campaign(), out, **kw)
    assert snapshot(out) == before


# --- progress after a resume ---------------------------------------------------------------


def _postfix(text: str) -> dict[str, int]:
    found = re.findall(r"errors=(\d+), not_completed=(\d+), redraws=(\d+)", text)
    assert found, text
    return dict(zip(("errors", "not_completed", "redraws"), map(int, found[-1]), strict=True))


def test_progress_counts_the_resumed_rows(reference, tmp_path, capsys):
    out = tmp_path / "p"
    # an obstacle near the start: runs 3 (resumed) and 6 (new) are redrawn once each
    c = campaign(set={"obstacles[0]": {"x": 0.4, "y": 0.0, "radius": 0.1}})
    with pytest.raises(KeyboardInterrupt):
        run(c, out, run_fn=Interrupt(after=9))
    capsys.readouterr()
    res = run(c, out, progress=True)
    err = capsys.readouterr().err
    assert res.resumed_rows == 9 and res.new_rows == 7
    df = res.results
    first = err.splitlines()[0] if "\r" not in err else err.split("\r")[1]
    assert "9/16" in first and _postfix(first) == {
        "errors": 0, "redraws": 1,
        "not_completed": int((~df["status"].isin(["completed", "error"]) & (df.index < 9)).sum()),
    }
    assert _postfix(err) == {
        "errors": int((df["status"] == "error").sum()),
        "not_completed": int((~df["status"].isin(["completed", "error"])).sum()),
        "redraws": int(df.drop_duplicates("run")["redraws"].sum()),
    }
    assert _postfix(err)["redraws"] == res.summary["redraws"]["total"] == 2


# --- a killed driver -----------------------------------------------------------------------


def test_killed_driver_workers_exit_quietly_and_resume_is_exact(reference, tmp_path):
    out = tmp_path / "kill"
    proc = start_in_a_process(tmp_path, out, 0.4, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, start_new_session=True)
    try:
        if not wait_for_rows(out / JOURNAL, 3):
            pytest.fail("the campaign wrote no rows")
        time.sleep(0.2)  # both workers busy with a task when the driver dies
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # the workers hold stderr open until they exit: EOF means every one of them is gone
        err = proc.stderr.read().decode()
    finally:
        proc.stderr.close()
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # any worker of this test still running
        except ProcessLookupError:
            pass
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    res = run(campaign(), out)
    assert res.resumed_rows >= 3 and res.resumed_rows + res.new_rows == 16
    assert compare_results(res.results, reference[1].results) == []


# --- replays -------------------------------------------------------------------------------


def test_a_replay_is_not_compared_with_another_campaign(reference, tmp_path):
    ref_dir, _ = reference
    other = campaign(name="other-study")
    with pytest.raises(CampaignError) as err:
        replay(other, 1, tmp_path / "r", run_fn=synthetic_run, compare_with=ref_dir)
    assert str(err.value) == (
        f"{ref_dir} holds campaign 'synthetic' (fingerprint {campaign().fingerprint()}), not "
        f"'other-study' (fingerprint {other.fingerprint()})")
    with pytest.raises(CampaignError, match="holds another version of campaign 'synthetic'"):
        replay(campaign(seed=9), 1, tmp_path / "r", run_fn=synthetic_run, compare_with=ref_dir)
    with pytest.raises(CampaignError, match="results.parquet holds campaign 'synthetic', not"):
        replay(other, 1, tmp_path / "r", run_fn=synthetic_run,
               compare_with=ref_dir / "results.parquet")
    assert not (tmp_path / "r").exists()
    res = CliRunner().invoke(app, ["campaign", str(_file(tmp_path, other)), "--replay", "1",
                                   "--out", str(tmp_path / "r"), "--compare", str(ref_dir)])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "holds campaign 'synthetic'" in res.stderr and not (tmp_path / "r").exists()


# --- the command line with the synthetic run ---------------------------------------------------


def test_cli_warns_once_and_counts_resumed_rows(reference, tmp_path, monkeypatch):
    monkeypatch.setattr(worker_module, "run_simulation", synthetic_run)
    out = copy_of(reference, tmp_path)
    lines = (out / JOURNAL).read_bytes().split(b"\n")
    lines[2] = b"[1, 2, 3]"
    (out / JOURNAL).write_bytes(b"\n".join(lines))
    (out / "campaign.json").write_text("garbage")
    spec = _file(tmp_path, campaign())
    res = CliRunner().invoke(app, ["campaign", str(spec), "--out", str(out), "--workers", "0",
                                   "--no-plots"])
    assert res.exit_code == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 2, res.stderr
    assert "journal.jsonl: skipped 1 damaged line: line 3 (JSON list" in warnings[0]
    assert "campaign.json was not JSON; rebuilt it" in warnings[1]
    assert "Traceback" not in res.stderr
    assert "synthetic: 1 new rows, 15 resumed" in res.stdout
    assert _postfix(res.stderr) == {
        "errors": 0,
        "not_completed": int((reference[1].results["status"] != "completed").sum()),
        "redraws": int(reference[1].results.drop_duplicates("run")["redraws"].sum()),
    }


def test_report_shows_progress_on_a_terminal(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    runner = CliRunner()
    tty = {"TTY_COMPATIBLE": "1", "TTY_INTERACTIVE": "1", "COLUMNS": "120"}
    res = runner.invoke(app, ["report", str(out), "--no-plots"], env=tty)
    assert res.exit_code == 0 and "report" in res.stderr and "2/2" in res.stderr, res.stderr
    res = runner.invoke(app, ["report", str(out), "--no-plots", "--no-progress"], env=tty)
    assert res.exit_code == 0 and res.stderr == ""
    # labels are not markup: a directory named like a rich tag shows as it is
    odd = tmp_path / "runs [s]"
    shutil.copytree(out, odd)
    res = runner.invoke(app, ["report", str(odd), "--no-plots"], env=tty)
    assert res.exit_code == 0 and "runs [s]" in res.stderr, res.stderr
