"""Distributions a campaign samples scenario fields from.

Each ``vary`` entry of a campaign file is a mapping with exactly one of these keys:

==========================  ==================================================================
``{choice: [v1, v2, ...]}``  one of the values, uniformly (or with ``weights: [w1, w2, ...]``);
                             values may be anything the field accepts (numbers, lists, mappings)
``{uniform: [low, high]}``   a float uniform on ``[low, high)``; float fields only
``{normal: [mean, std]}``    a float ``mean + std * N(0, 1)``; float fields only
``{randint: [low, high]}``   an integer uniform on ``low..high`` (both included); integer fields
``{jitter: [a1, a2, ...]}``  additive noise: component ``k`` of the scenario's value gets
                             ``+ U(-a_k, a_k)`` (uniform, half-width ``a_k >= 0``). The components
                             are a float field itself, the elements of a list of floats, or the
                             float fields of a mapping in their order (an obstacle: ``x, y,
                             radius``). A single number applies to every component.
==========================  ==================================================================
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from omnifault.campaign.paths import PathError

DISTRIBUTIONS: tuple[str, ...] = ("choice", "uniform", "normal", "randint", "jitter")


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def check_target(self, path: str, value: Any) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def sample(self, rng: np.random.Generator, current: Any) -> Any:  # pragma: no cover
        raise NotImplementedError

    def spec(self) -> dict[str, Any]:
        """The mapping as written in a campaign file."""
        return self.model_dump(mode="json", exclude_none=True)


class Choice(_Dist):
    choice: list[Any]
    weights: list[float] | None = None

    def check_target(self, path: str, value: Any) -> None:
        return None  # each value is checked against the scenario by the campaign

    def sample(self, rng: np.random.Generator, current: Any) -> Any:
        p = None
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float)
            p = w / w.sum()
        return copy.deepcopy(self.choice[int(rng.choice(len(self.choice), p=p))])


class Uniform(_Dist):
    uniform: tuple[float, float]

    def check_target(self, path: str, value: Any) -> None:
        _need_float(path, value, "uniform")

    def sample(self, rng: np.random.Generator, current: Any) -> Any:
        lo, hi = self.uniform
        return float(rng.uniform(lo, hi))


class Normal(_Dist):
    normal: tuple[float, float]

    def check_target(self, path: str, value: Any) -> None:
        _need_float(path, value, "normal")

    def sample(self, rng: np.random.Generator, current: Any) -> Any:
        mean, std = self.normal
        return float(mean + std * rng.standard_normal())


class RandInt(_Dist):
    randint: tuple[int, int]

    def check_target(self, path: str, value: Any) -> None:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PathError(
                f"vary {path!r}: randint samples an integer but the field holds "
                f"{_describe(value)}; use uniform / normal for a float field, choice otherwise"
            )

    def sample(self, rng: np.random.Generator, current: Any) -> Any:
        lo, hi = self.randint
        return int(rng.integers(lo, hi + 1))


class Jitter(_Dist):
    jitter: float | list[float]

    def _components(self, path: str, value: Any) -> int:
        if _is_float(value):
            n = 1
        elif isinstance(value, list) and value and all(_is_float(v) for v in value):
            n = len(value)
        elif isinstance(value, dict) and any(_is_float(v) for v in value.values()):
            n = sum(1 for v in value.values() if _is_float(v))
        else:
            raise PathError(
                f"vary {path!r}: jitter adds noise to float values but the field holds "
                f"{_describe(value)}"
            )
        if isinstance(self.jitter, list) and len(self.jitter) != n:
            raise PathError(
                f"vary {path!r}: jitter has {len(self.jitter)} half-width(s) but the field has "
                f"{n} float component(s) ({_describe(value)}); give {n} or a single number"
            )
        return n

    def check_target(self, path: str, value: Any) -> None:
        self._components(path, value)

    def _half_widths(self, n: int) -> list[float]:
        if isinstance(self.jitter, list):
            return [float(a) for a in self.jitter]
        return [float(self.jitter)] * n

    def sample(self, rng: np.random.Generator, current: Any) -> Any:
        if _is_number(current):
            widths = self._half_widths(1)
            if len(widths) != 1:
                raise ValueError(f"jitter has {len(widths)} half-widths for one value")
            return float(current + rng.uniform(-widths[0], widths[0]))
        if isinstance(current, list):
            widths = self._half_widths(len(current))
            if len(widths) != len(current):
                raise ValueError(
                    f"jitter has {len(widths)} half-widths for {len(current)} values"
                )
            return [
                float(v + rng.uniform(-ak, ak)) for v, ak in zip(current, widths, strict=True)
            ]
        if not isinstance(current, dict):
            raise ValueError(f"jitter adds noise to float values, not to {_describe(current)}")
        keys = [k for k, v in current.items() if _is_float(v)]
        widths = self._half_widths(len(keys))
        if len(widths) != len(keys):
            raise ValueError(f"jitter has {len(widths)} half-widths for {len(keys)} float fields")
        out = dict(current)
        for k, ak in zip(keys, widths, strict=True):
            out[k] = float(current[k] + rng.uniform(-ak, ak))
        return out


Distribution = Choice | Uniform | Normal | RandInt | Jitter

_CLASSES: dict[str, type[_Dist]] = {
    "choice": Choice, "uniform": Uniform, "normal": Normal, "randint": RandInt, "jitter": Jitter,
}


def parse_distribution(path: str, raw: Any) -> Distribution:
    """Validate one ``vary`` entry; the message names ``path`` and the bad parameter."""
    if isinstance(raw, _Dist):
        return raw  # type: ignore[return-value]
    allowed = ", ".join(DISTRIBUTIONS)
    if not isinstance(raw, dict):
        raise ValueError(
            f"vary {path!r}: expected a mapping like {{uniform: [5.0, 30.0]}} with one of "
            f"{allowed}; got {raw!r}"
        )
    kinds = [k for k in raw if k in _CLASSES]
    unknown = [k for k in raw if k not in _CLASSES and k != "weights"]
    if unknown:
        raise ValueError(
            f"vary {path!r}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"distributions: {allowed} (choice may add weights)"
        )
    if len(kinds) != 1:
        raise ValueError(
            f"vary {path!r}: give exactly one distribution ({allowed}); got {list(raw)}"
        )
    kind = kinds[0]
    if "weights" in raw and kind != "choice":
        raise ValueError(f"vary {path!r}: weights only go with choice, not {kind}")
    p = raw[kind]
    if kind == "choice":
        if not isinstance(p, list) or not p:
            raise ValueError(f"vary {path!r}: choice needs a non-empty list of values, got {p!r}")
        w = raw.get("weights")
        if w is not None:
            if (
                not isinstance(w, list) or len(w) != len(p)
                or not all(_is_number(x) and _finite(x) and x >= 0 for x in w)
                or not 0 < sum(w) < math.inf
            ):
                raise ValueError(
                    f"vary {path!r}: choice weights must be {len(p)} finite numbers >= 0 with a "
                    f"positive, finite sum (one per value), got {w!r}"
                )
            return Choice(choice=p, weights=[float(x) for x in w])
        return Choice(choice=p)
    if kind == "jitter":
        if _is_number(p):
            a = [p]
        elif isinstance(p, list) and p and all(_is_number(x) for x in p):
            a = p
        else:
            raise ValueError(
                f"vary {path!r}: jitter needs a number or a list of numbers (half-widths), "
                f"got {p!r}"
            )
        if not all(_finite(x) and x >= 0 for x in a):
            raise ValueError(
                f"vary {path!r}: jitter half-widths must be finite and >= 0, got {p!r}"
            )
        return Jitter(jitter=float(p) if _is_number(p) else [float(x) for x in p])
    if not isinstance(p, list) or len(p) != 2 or not all(_is_number(x) for x in p):
        names = {"uniform": "[low, high]", "normal": "[mean, std]", "randint": "[low, high]"}
        raise ValueError(f"vary {path!r}: {kind} needs {names[kind]}, got {p!r}")
    a, b = p
    if not (_finite(a) and _finite(b)):
        raise ValueError(f"vary {path!r}: {kind} parameters must be finite, got {p!r}")
    if kind == "uniform":
        if a > b:
            raise ValueError(f"vary {path!r}: uniform needs low <= high, got {p!r}")
        return Uniform(uniform=(float(a), float(b)))
    if kind == "normal":
        if b < 0:
            raise ValueError(f"vary {path!r}: normal needs std >= 0, got {p!r}")
        return Normal(normal=(float(a), float(b)))
    if not all(isinstance(x, int) or float(x).is_integer() for x in p):
        raise ValueError(f"vary {path!r}: randint needs integer bounds, got {p!r}")
    if a > b:
        raise ValueError(f"vary {path!r}: randint needs low <= high, got {p!r}")
    if not (-(2**63) <= a and b < 2**63 - 1):
        raise ValueError(f"vary {path!r}: randint bounds must be 64-bit integers, got {p!r}")
    return RandInt(randint=(int(a), int(b)))


def _finite(x: Any) -> bool:
    """A finite number a float can hold (an integer too large for a float is not)."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _is_float(x: Any) -> bool:
    return isinstance(x, float)


def _need_float(path: str, value: Any, kind: str) -> None:
    if not _is_float(value):
        hint = (
            "use randint or choice for an integer field"
            if _is_number(value)
            else "use jitter for a list or mapping of floats, or address one component "
            "(e.g. start[0])"
        )
        raise PathError(
            f"vary {path!r}: {kind} samples one float but the field holds {_describe(value)}; "
            f"{hint}"
        )


def _describe(value: Any) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)} ({value!r})"
    if isinstance(value, dict):
        return f"a mapping ({value!r})"
    return f"{type(value).__name__} {value!r}"
