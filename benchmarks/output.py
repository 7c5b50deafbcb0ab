"""What every benchmark script does with its figures: the machine's load beside them, one JSON
file of the whole report."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def load_average() -> list[float]:
    """The 1, 5 and 15 min load averages, rounded to 0.01."""
    return [round(x, 2) for x in os.getloadavg()]


def write_report(report: Any, out: str | Path) -> Path:
    """Write ``report`` as indented JSON (values JSON does not know as their ``str``) and say
    where."""
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, default=str) + "\n")
    print(f"wrote {path}")
    return path
