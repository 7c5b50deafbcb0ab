"""Shared fixtures: the benchmark scripts of ``benchmarks/`` as modules."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType

import pytest
from hypothesis import settings

# property tests draw the same examples on every run (a CI run cannot fail on a new draw);
# HYPOTHESIS_PROFILE=explore searches afresh
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

#: The source repository's benchmark scripts (they import each other by name).
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="session")
def benchmark_module() -> Iterator[Callable[[str], ModuleType]]:
    """``benchmark_module("nmpc")`` imports ``benchmarks/nmpc.py`` (the directory is on the
    import path for the session, as when a script runs)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(BENCHMARKS))
        yield importlib.import_module
