"""Campaign files: validated settings, the base scenario, and per-run sampling.

A campaign file is a YAML mapping (unknown keys refused)::

    name: paper-faults
    scenario: paper              # built-in name, or a path (relative to the campaign file)
    runs: 500
    seed: 1                      # root seed: run i uses SeedSequence(seed).spawn(runs)[i]
    controllers: [fault-aware, unaware, oracle]
    set:                         # optional: fixed changes to the scenario before sampling
      duration: 40.0
    vary:                        # each entry samples one scenario field per run
      faults[0].wheel: {choice: [1, 2, 3]}
      faults[0].time: {uniform: [5.0, 30.0]}
      noise.pose_std: {choice: [[0.01, 0.01, 0.01], [0.03, 0.03, 0.02]]}
      start: {jitter: [0.2, 0.2, 0.3]}
      obstacles[*]: {jitter: [0.2, 0.2, 0.0]}
    executor: local              # or dask (with scheduler: tcp://HOST:PORT)
    max_redraws: 100

Seeds. The root ``SeedSequence(seed)`` spawns one child per run; run ``i``'s child spawns two
more: the first drives the sampling of its parameters (and every redraw), the second gives the
run's simulator seed (one integer, the same for every controller of the run: the controllers
are compared on identical noise). Spawned children depend only on ``(seed, i)``, so ``runs`` can
be raised later and every earlier run keeps its parameters and seed.

Sampling. The ``vary`` entries are applied in file order to a fresh copy of the base scenario;
``[*]`` expands to every element (each sampled independently). ``jitter`` is added to the base
value (see :mod:`omnifault.campaign.distributions`). If the sampled scenario does not validate
(e.g. a jittered start inside an obstacle), the whole draw is repeated from the run's own stream,
at most ``max_redraws`` times; the number of redraws is recorded with the run.
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from omnifault.campaign.distributions import Distribution, parse_distribution
from omnifault.campaign.paths import PathError, expand_path, get_path, set_path
from omnifault.sim.controllers import CONTROLLERS

#: A Dask scheduler address: ``scheme://HOST:PORT`` with a scheme Dask speaks.
SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls|ws|wss|ucx|inproc)://\S+$")


class CampaignError(ValueError):
    """A campaign file, argument or directory that is refused; one line naming the field,
    path or file."""


class CampaignWarning(UserWarning):
    """Something a campaign repaired or passed over (a damaged journal line, a rebuilt
    ``campaign.json``, an unreadable results file); one line naming the file."""


class CampaignSpec(BaseModel):
    """The campaign file, validated (see the module docstring for the format)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, populate_by_name=True)

    name: str = Field(min_length=1)
    description: str = ""
    scenario: str = Field(min_length=1, description="built-in scenario name or YAML path")
    runs: int = Field(ge=1, le=10_000_000)
    seed: int = Field(0, ge=0)
    controllers: list[str] = Field(default_factory=lambda: ["fault-aware"], min_length=1)
    set_: dict[str, Any] = Field(default_factory=dict, alias="set")
    vary: dict[str, Distribution] = Field(default_factory=dict)
    executor: Literal["local", "dask"] = "local"
    scheduler: str | None = Field(None, description="Dask scheduler address tcp://HOST:PORT")
    workers: int | None = Field(None, ge=1, description="local worker processes")
    max_redraws: int = Field(100, ge=0, le=100_000)
    store_paths: bool = Field(True, description="keep a decimated driven path per row")
    path_points: int = Field(150, ge=2, le=100_000)

    @field_validator("controllers")
    @classmethod
    def _controllers(cls, v: list[str]) -> list[str]:
        bad = [c for c in v if c not in CONTROLLERS]
        if bad:
            raise ValueError(
                f"unknown controller(s) {bad}; allowed: {', '.join(CONTROLLERS)}"
            )
        if len(set(v)) != len(v):
            raise ValueError(f"controllers lists a controller twice: {v}")
        return v

    @field_validator("vary", mode="before")
    @classmethod
    def _vary(cls, v: Any) -> Any:
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise ValueError(f"vary must map field paths to distributions, got {v!r}")
        return {str(path): parse_distribution(str(path), raw) for path, raw in v.items()}

    @field_validator("set_", mode="before")
    @classmethod
    def _set(cls, v: Any) -> Any:
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise ValueError(f"set must map field paths to values, got {v!r}")
        return v

    @field_validator("scheduler")
    @classmethod
    def _scheduler(cls, v: str | None) -> str | None:
        if v is not None and not SCHEDULER_ADDRESS.match(v):
            raise ValueError(f"scheduler must be an address like tcp://HOST:PORT, got {v!r}")
        return v

    def to_file_dict(self) -> dict[str, Any]:
        """The spec as it would be written in a campaign file."""
        d = self.model_dump(mode="json", by_alias=True, exclude={"vary"})
        d["vary"] = {k: dist.spec() for k, dist in self.vary.items()}
        return d


@dataclass
class RunSample:
    """What one run of a campaign simulates.

    Attributes
    ----------
    run : int
        Run index ``0..runs-1``.
    seed : int
        Simulator seed (noise) of every controller of this run.
    scenario : dict or None
        The sampled scenario mapping (``None`` when no valid draw was found).
    params : dict
        Sampled value per concrete path, e.g. ``{"faults[0].time": 12.3}``.
    redraws : int
        Draws rejected as invalid before this one.
    error : str or None
        Why no valid scenario was found (after ``max_redraws`` redraws).
    """

    run: int
    seed: int
    scenario: dict[str, Any] | None
    params: dict[str, Any]
    redraws: int
    error: str | None = None


@dataclass
class Campaign:
    """A validated campaign: the spec, its base scenario and the resolved ``vary`` entries.

    Build it with :func:`load_campaign` or :func:`campaign_from_dict`.
    """

    spec: CampaignSpec
    base: dict[str, Any]
    source: str = "campaign"
    entries: list[tuple[str, Distribution]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def controllers(self) -> list[str]:
        return list(self.spec.controllers)

    def with_runs(self, runs: int) -> Campaign:
        """The same campaign with another number of runs (earlier runs are unchanged)."""
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise CampaignError(f"runs must be an integer >= 1, got {runs!r}")
        spec = self.spec.model_copy(update={"runs": runs})
        return Campaign(spec=spec, base=self.base, source=self.source, entries=self.entries)

    def fingerprint(self) -> str:
        """Hash of everything that decides the rows (not ``runs`` nor where they execute)."""
        spec = self.spec.to_file_dict()
        for k in ("runs", "executor", "scheduler", "workers", "description"):
            spec.pop(k, None)
        blob = json.dumps({"spec": spec, "base": self.base}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def run_seeds(self, run: int) -> tuple[np.random.SeedSequence, int]:
        """(sampling seed sequence, simulator seed) of run ``run``."""
        if not 0 <= run < self.spec.runs:
            raise CampaignError(
                f"run {run} does not exist: the campaign has runs 0..{self.spec.runs - 1}"
            )
        child = np.random.SeedSequence(self.spec.seed, spawn_key=(run,))
        sample_ss, sim_ss = child.spawn(2)
        return sample_ss, int(sim_ss.generate_state(1, np.uint32)[0])

    def sample(self, run: int) -> RunSample:
        """Sample run ``run``'s scenario, redrawing invalid ones from the run's own stream."""
        from omnifault.config import scenario_from_dict

        sample_ss, seed = self.run_seeds(run)
        rng = np.random.default_rng(sample_ss)
        last = ""
        params: dict[str, Any] = {}
        for attempt in range(self.spec.max_redraws + 1):
            draft = copy.deepcopy(self.base)
            params = {}
            try:
                for path, dist in self.entries:
                    value = dist.sample(rng, get_path(draft, path))
                    set_path(draft, path, value)
                    params[path] = copy.deepcopy(value)
                sc = scenario_from_dict(draft, f"run {run} sampled scenario")
            except (ValueError, TypeError, LookupError, ArithmeticError) as err:
                # ScenarioError, PathError (an earlier entry changed the structure), overflow
                last = str(err) or type(err).__name__
                continue
            return RunSample(run, seed, sc.model_dump(mode="json"), params, attempt)
        return RunSample(
            run, seed, None, params, self.spec.max_redraws,
            error=f"no valid scenario in {self.spec.max_redraws + 1} draws; last: {last}",
        )


def campaign_from_dict(
    data: dict[str, Any], source: str = "campaign", base_dir: str | Path | None = None
) -> Campaign:
    """Validate a campaign mapping against its scenario; raise :class:`CampaignError`."""
    from omnifault.config import ScenarioError, load_scenario, scenario_from_dict

    if data is None:
        raise CampaignError(f"{source} is empty: a campaign file is a YAML mapping (name, "
                            "scenario, runs, ...)")
    if not isinstance(data, dict):
        raise CampaignError(f"{source} must be a YAML mapping, got {type(data).__name__}")
    try:
        spec = CampaignSpec.model_validate(data)
    except ValidationError as err:
        raise CampaignError(_format(err, source)) from None
    except RecursionError:
        raise CampaignError(f"{source} nests too deeply") from None

    ref = spec.scenario
    candidate = Path(ref)
    if base_dir is not None and not candidate.is_absolute() and (
        candidate.suffix in (".yaml", ".yml") or "/" in ref
    ):
        candidate = Path(base_dir) / candidate
        ref = str(candidate)
    try:
        base = load_scenario(ref).model_dump(mode="json")
    except ScenarioError as err:
        raise CampaignError(f"{source}: scenario: {err}") from None
    except (OSError, ValueError) as err:  # a name too long for a path, a NUL byte, ...
        reason = getattr(err, "strerror", None) or str(err)
        shown = ref if len(ref) <= 80 else ref[:77] + "..."
        raise CampaignError(f"{source}: scenario: {shown!r} cannot be read ({reason})") from None

    for path, value in spec.set_.items():
        try:
            targets = expand_path(path, base)
        except PathError as err:
            raise CampaignError(f"{source}: set: {err}") from None
        for t in targets:
            set_path(base, t, copy.deepcopy(value))
    if spec.set_:
        try:
            base = scenario_from_dict(base, "scenario after set").model_dump(mode="json")
        except ScenarioError as err:
            raise CampaignError(f"{source}: set: {err}") from None

    entries: list[tuple[str, Distribution]] = []
    for path, dist in spec.vary.items():
        try:
            targets = expand_path(path, base)
        except PathError as err:
            raise CampaignError(f"{source}: vary: {err}") from None
        try:
            for t in targets:
                dist.check_target(t, get_path(base, t))
        except PathError as err:
            raise CampaignError(f"{source}: {err}") from None
        entries.extend((t, dist) for t in targets)
        _probe(source, path, targets, dist, base)
    return Campaign(spec=spec, base=base, source=source, entries=entries)


def _probe(source: str, path: str, targets: list[str], dist: Distribution, base: dict) -> None:
    """Refuse choice values and randint bounds that no scenario could accept."""
    from omnifault.config import ScenarioError, scenario_from_dict

    if dist.__class__.__name__ == "Choice":
        values = list(dist.choice)  # type: ignore[union-attr]
        what = "choice value"
    elif dist.__class__.__name__ == "RandInt":
        values = list(dist.randint)  # type: ignore[union-attr]
        what = "randint bound"
    else:
        return
    for value in values:
        draft = copy.deepcopy(base)
        for t in targets:
            set_path(draft, t, copy.deepcopy(value))
        try:
            scenario_from_dict(draft, "scenario")
        except ScenarioError as err:
            raise CampaignError(
                f"{source}: vary {path!r}: {what} {value!r} makes the scenario invalid: {err}"
            ) from None


def _format(err: ValidationError, source: str) -> str:
    """One line naming each wrong field (``vary``, ``set`` and ``faults[0].time`` alike)."""
    from omnifault.config.files import format_validation_error

    text = format_validation_error(err, source)
    # the vary / set checks name their own entry ("vary 'x': ..."): say it once
    return re.sub(r"\b(vary|set): (?=\1 )", "", text)


def _builtin_dir() -> Any:
    return resources.files("omnifault.campaign") / "files"


def list_campaigns() -> list[str]:
    """Names of the built-in campaign files."""
    d = _builtin_dir()
    if not d.is_dir():
        return []
    return sorted(p.name.removesuffix(".yaml") for p in d.iterdir() if p.name.endswith(".yaml"))


def _builtin_text(name: str) -> str:
    res = _builtin_dir() / f"{name}.yaml"
    if not res.is_file():
        names = ", ".join(list_campaigns()) or "none"
        raise CampaignError(
            f"no campaign file {name!r} and no built-in campaign of that name "
            f"(built-ins: {names})"
        )
    return str(res.read_text(encoding="utf-8"))


def _is_path(name_or_path: str | Path) -> bool:
    text = str(name_or_path)
    path = Path(text)
    if isinstance(name_or_path, Path) or path.suffix in (".yaml", ".yml") or "/" in text:
        return True
    try:
        return path.exists()
    except (OSError, ValueError):  # a name too long, or with a NUL byte, is no file
        return False


def load_campaign(name_or_path: str | Path) -> Campaign:
    """Load and validate a campaign file (a path, or the name of a built-in campaign).

    Raises :class:`CampaignError` with one line naming the file and the field.
    """
    from omnifault.config.files import parse_yaml, read_text_file

    if _is_path(name_or_path):
        path = Path(name_or_path)
        source, base_dir = str(path), path.parent
        try:
            text = read_text_file(path, "campaign file", error=CampaignError)
        except (OSError, ValueError) as err:
            if isinstance(err, CampaignError):
                raise
            raise CampaignError(f"campaign file {source!r} cannot be read: {err}") from None
    else:
        source, base_dir = f"built-in campaign {str(name_or_path)!r}", None
        text = _builtin_text(str(name_or_path))
    data = parse_yaml(text, source, error=CampaignError)
    return campaign_from_dict(data, source, base_dir=base_dir)


def describe_campaigns() -> dict[str, str]:
    """``{name: one-line description}`` of every built-in campaign file."""
    from omnifault.config.files import parse_yaml

    out = {}
    for name in list_campaigns():
        data = parse_yaml(_builtin_text(name), name, error=CampaignError)
        desc = data.get("description", "") if isinstance(data, dict) else ""
        out[name] = " ".join(str(desc).split())
    return out
