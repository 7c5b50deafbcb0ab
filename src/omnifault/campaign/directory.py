"""Which campaign a campaign directory holds, and whether a campaign may resume into it.

Two witnesses tell a directory's campaign: ``campaign.json`` (its ``fingerprint``) and the
records of ``journal.jsonl`` (each carries the fingerprint of the campaign that wrote it). The
journal is the source of truth, so the directory's identity does not depend on
``campaign.json`` being intact:

* rows of another campaign in the journal, or an intact ``campaign.json`` of another
  campaign: refused, naming both campaigns;
* a missing or damaged ``campaign.json`` beside a journal whose rows are all this campaign's
  (or that holds no rows): rebuilt, with a warning;
* a damaged ``campaign.json`` beside rows that do not record their fingerprint (written by an
  older omnifault): refused, nothing can tell whose they are.

Everything here only reads; :func:`resume_warnings` raises :class:`CampaignError` or returns
the warnings to give once the directory is written.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omnifault.campaign.journal import JOURNAL, Journal, JournalContents, describe_skipped
from omnifault.campaign.spec import Campaign, CampaignError

META = "campaign.json"


@dataclass
class DirectoryState:
    """What a campaign directory holds (read without changing anything).

    Attributes
    ----------
    path : Path
    meta : dict or None
        ``campaign.json`` if it is intact (a JSON object with a string ``fingerprint``).
    meta_problem : str or None
        Why ``meta`` is ``None`` (``"missing"``, ``"not JSON"``, ...).
    journal : JournalContents
    """

    path: Path
    meta: dict[str, Any] | None
    meta_problem: str | None
    journal: JournalContents


def _read_meta(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    if not path.exists():
        return None, "missing"
    try:
        raw = path.read_bytes()
    except OSError as err:
        return None, f"unreadable ({err.strerror or err})"
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "not UTF-8 text"
    except (ValueError, RecursionError):
        return None, "not JSON"
    if not isinstance(data, dict) or not isinstance(data.get("fingerprint"), str):
        return None, "not a campaign.json (no fingerprint)"
    return data, None


def read_directory(path: str | Path) -> DirectoryState:
    """``campaign.json`` and the journal of ``path`` (a directory that may not exist yet)."""
    p = Path(path)
    meta, problem = _read_meta(p / META)
    try:
        journal = Journal(p / JOURNAL).read()
    except OSError as err:
        raise CampaignError(
            f"{str(p / JOURNAL)!r} cannot be read: {err.strerror or err}"
        ) from None
    return DirectoryState(path=p, meta=meta, meta_problem=problem, journal=journal)


def _journal_campaigns(records: list[dict[str, Any]]) -> tuple[dict[str, tuple[Any, int]], int]:
    """``{fingerprint: (campaign name, rows)}`` of the records, and how many have none."""
    counts: Counter[str] = Counter()
    names: dict[str, Any] = {}
    legacy = 0
    for r in records:
        fp = r.get("fingerprint")
        if fp is None:
            legacy += 1
            continue
        counts[fp] += 1
        names.setdefault(fp, r.get("campaign"))
    return {fp: (names[fp], n) for fp, n in counts.items()}, legacy


def other_campaign(where: str, name: Any, fingerprint: str | None, campaign: Campaign) -> str:
    """``WHERE holds campaign X, not Y``, with both fingerprints when they are known."""
    fp = campaign.fingerprint()
    if name == campaign.name and fingerprint is not None:
        return (
            f"{where} holds another version of campaign {name!r} (fingerprint {fingerprint}; "
            f"this campaign file gives {fp}: its settings or scenario differ)"
        )
    held = f" (fingerprint {fingerprint})" if fingerprint is not None else ""
    return f"{where} holds campaign {name!r}{held}, not {campaign.name!r} (fingerprint {fp})"


def held_campaign(state: DirectoryState) -> tuple[Any, str | None]:
    """``(name, fingerprint)`` of the campaign a directory holds (journal first), or Nones."""
    found, _ = _journal_campaigns(state.journal.records)
    if len(found) == 1:
        ((fp, (name, _)),) = found.items()
        return name, fp
    if state.meta is not None:
        return state.meta.get("name"), state.meta["fingerprint"]
    return None, None


def resume_warnings(campaign: Campaign, state: DirectoryState) -> list[str]:
    """Refuse (``CampaignError``) a directory of another campaign; else the warnings to give.

    See the module docstring for the cases.
    """
    out = str(state.path)
    fp = campaign.fingerprint()
    found, legacy = _journal_campaigns(state.journal.records)
    use_other = ": use another --out directory"
    if len(found) > 1:
        listed = ", ".join(f"{n!r} (fingerprint {f}, {k} rows)" for f, (n, k) in found.items())
        raise CampaignError(f"{out}/{JOURNAL} mixes rows of {len(found)} campaigns: {listed}"
                            f"{use_other}")
    for other_fp, (name, n) in found.items():
        if other_fp != fp:
            raise CampaignError(
                other_campaign(out, name, other_fp, campaign) + f" ({n} rows in {JOURNAL})"
                + use_other
            )
    meta = state.meta
    if meta is not None and meta["fingerprint"] != fp:
        raise CampaignError(
            other_campaign(out, meta.get("name"), meta["fingerprint"], campaign)
            + f" (its {META})" + use_other
        )
    names = {r.get("campaign") for r in state.journal.records if r.get("fingerprint") is None}
    if legacy and names - {campaign.name}:
        name = sorted(map(str, names - {campaign.name}))[0]
        raise CampaignError(other_campaign(out, name, None, campaign) + use_other)
    warnings: list[str] = []
    if state.journal.skipped:
        warnings.append(
            describe_skipped(state.path / JOURNAL, state.journal.skipped)
            + "; the rows they held, if any, are run again"
        )
    if meta is not None or (state.meta_problem == "missing" and not state.journal.records
                            and not state.journal.skipped):
        return warnings  # intact, or a new directory
    if legacy:
        raise CampaignError(
            f"{out}/{META} is {state.meta_problem} and the {legacy} rows of {JOURNAL} do not "
            f"record their campaign's fingerprint (written by an older omnifault): restore "
            f"{META} or use another --out directory"
        )
    n = len(state.journal.records)
    why = (f"all {n} rows of {JOURNAL} carry this campaign's fingerprint ({fp})" if n
           else f"{JOURNAL} holds no rows")
    warnings.append(f"{out}/{META} was {state.meta_problem}; rebuilt it for campaign "
                    f"{campaign.name!r}: {why}")
    return warnings
