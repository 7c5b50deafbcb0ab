"""The synthetic campaign several test files run: its file, and how they run it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

from omnifault.campaign import Campaign, CampaignOutcome, campaign_from_dict, run_campaign
from omnifault.campaign.synthetic import synthetic_run

SPEC: dict[str, Any] = {
    "name": "synthetic",
    "scenario": "paper-obstacles",
    "runs": 8,
    "seed": 4,
    "controllers": ["fault-aware", "unaware"],
    "vary": {
        "faults[0].wheel": {"choice": [1, 2, 3]},
        "faults[0].time": {"uniform": [5.0, 30.0]},
        "start": {"jitter": [0.2, 0.2, 0.3]},
        "obstacles[*]": {"jitter": [0.2, 0.2, 0.0]},
    },
}


def campaign(**changes: Any) -> Campaign:
    """The synthetic campaign, with some of its keys changed."""
    return campaign_from_dict({**SPEC, **changes})


def run(c: Campaign, out: Any, **kw: Any) -> CampaignOutcome:
    """``run_campaign`` with the synthetic run function, no progress bar and no figures."""
    kw.setdefault("run_fn", synthetic_run)
    kw.setdefault("progress", False)
    kw.setdefault("figures", False)
    return run_campaign(c, out, **kw)


class Interrupt:
    """Run function that presses Ctrl-C before its ``after``-th call."""

    def __init__(self, after: int) -> None:
        self.after = after
        self.calls = 0

    def __call__(self, scenario: dict[str, Any], controller: str, seed: int) -> Any:
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        return synthetic_run(scenario, controller, seed)


_SCRIPT = textwrap.dedent("""
    import functools, sys
    from omnifault.campaign import campaign_from_dict, run_campaign
    from omnifault.campaign.synthetic import synthetic_run
    if __name__ == "__main__":
        c = campaign_from_dict({spec!r})
        run_campaign(c, sys.argv[1], workers=2, progress=False, figures=False,
                     run_fn=functools.partial(synthetic_run, sleep_s={sleep_s!r}))
""")


def start_in_a_process(tmp: Path, out: Path, sleep_s: float, **popen: Any) -> subprocess.Popen:
    """The synthetic campaign in a process of its own (two worker processes, each row taking
    ``sleep_s``), writing to ``out``."""
    script = tmp / "campaign_script.py"
    script.write_text(_SCRIPT.format(spec=SPEC, sleep_s=sleep_s))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen([sys.executable, str(script), str(out)], env=env, **popen)


def wait_for_rows(journal: Path, rows: int, timeout_s: float = 60.0) -> bool:
    """Whether ``journal`` holds ``rows`` lines within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if journal.is_file() and journal.read_bytes().count(b"\n") >= rows:
            return True
        time.sleep(0.05)
    return False
