"""Monte Carlo fault-injection campaigns: sampling, execution, results, statistics.

>>> from omnifault.campaign import load_campaign, run_campaign   # doctest: +SKIP
>>> c = load_campaign("paper-faults")                             # doctest: +SKIP
>>> out = run_campaign(c, "out/campaign", workers=2)              # doctest: +SKIP
>>> out.summary["per_controller"]["fault-aware"]["success"]       # doctest: +SKIP

Runs execute in local worker processes by default (one solver per worker), on a Dask cluster
when asked (:class:`DaskExecutor`). Rows go to ``journal.jsonl`` as they finish and to
``results.parquet`` / ``results.csv``; re-running resumes. See :mod:`omnifault.campaign.spec`
for the campaign file format and :mod:`omnifault.campaign.summary` for the statistics.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from omnifault.campaign.cluster import SchedulerConnectionError
    from omnifault.campaign.distributions import (
        DISTRIBUTIONS,
    )
    from omnifault.campaign.executors import (
        DaskExecutor,
        InlineExecutor,
        LocalExecutor,
    )
    from omnifault.campaign.journal import SkippedLine
    from omnifault.campaign.paths import (
        PathError,
        expand_path,
        get_path,
        parse_path,
        set_path,
    )
    from omnifault.campaign.results import (
        MEASURED_COLUMNS,
        MEASURED_METRICS,
        compare_metrics,
        compare_results,
        read_results,
        row_metrics,
    )
    from omnifault.campaign.runner import (
        CampaignOutcome,
        ReplayResult,
        make_executor,
        parse_run_id,
        replay,
        run_campaign,
    )
    from omnifault.campaign.spec import (
        CONTROLLERS,
        Campaign,
        CampaignError,
        CampaignSpec,
        CampaignWarning,
        RunSample,
        campaign_from_dict,
        describe_campaigns,
        list_campaigns,
        load_campaign,
    )
    from omnifault.campaign.summary import (
        build_report,
        summarize,
        wilson_interval,
        write_report,
    )
    from omnifault.campaign.worker import (
        THREAD_ENV,
        execute_task,
        run_simulation,
    )

# Imported on first use, so a worker process that only needs omnifault.campaign.worker does
# not pay for pandas, pydantic and the rest.
_EXPORTS: dict[str, str] = {
    "CONTROLLERS": "omnifault.campaign.spec",
    "DISTRIBUTIONS": "omnifault.campaign.distributions",
    "MEASURED_COLUMNS": "omnifault.campaign.results",
    "MEASURED_METRICS": "omnifault.campaign.results",
    "THREAD_ENV": "omnifault.campaign.worker",
    "Campaign": "omnifault.campaign.spec",
    "CampaignError": "omnifault.campaign.spec",
    "CampaignOutcome": "omnifault.campaign.runner",
    "CampaignSpec": "omnifault.campaign.spec",
    "CampaignWarning": "omnifault.campaign.spec",
    "DaskExecutor": "omnifault.campaign.executors",
    "InlineExecutor": "omnifault.campaign.executors",
    "LocalExecutor": "omnifault.campaign.executors",
    "PathError": "omnifault.campaign.paths",
    "ReplayResult": "omnifault.campaign.runner",
    "RunSample": "omnifault.campaign.spec",
    "SchedulerConnectionError": "omnifault.campaign.cluster",
    "SkippedLine": "omnifault.campaign.journal",
    "build_report": "omnifault.campaign.summary",
    "campaign_from_dict": "omnifault.campaign.spec",
    "compare_metrics": "omnifault.campaign.results",
    "compare_results": "omnifault.campaign.results",
    "describe_campaigns": "omnifault.campaign.spec",
    "execute_task": "omnifault.campaign.worker",
    "expand_path": "omnifault.campaign.paths",
    "get_path": "omnifault.campaign.paths",
    "list_campaigns": "omnifault.campaign.spec",
    "load_campaign": "omnifault.campaign.spec",
    "make_executor": "omnifault.campaign.runner",
    "parse_path": "omnifault.campaign.paths",
    "parse_run_id": "omnifault.campaign.runner",
    "read_results": "omnifault.campaign.results",
    "replay": "omnifault.campaign.runner",
    "row_metrics": "omnifault.campaign.results",
    "run_campaign": "omnifault.campaign.runner",
    "run_simulation": "omnifault.campaign.worker",
    "set_path": "omnifault.campaign.paths",
    "summarize": "omnifault.campaign.summary",
    "wilson_interval": "omnifault.campaign.summary",
    "write_report": "omnifault.campaign.summary",
}

__all__ = [
    "CONTROLLERS",
    "DISTRIBUTIONS",
    "MEASURED_COLUMNS",
    "MEASURED_METRICS",
    "THREAD_ENV",
    "Campaign",
    "CampaignError",
    "CampaignOutcome",
    "CampaignSpec",
    "CampaignWarning",
    "DaskExecutor",
    "InlineExecutor",
    "LocalExecutor",
    "PathError",
    "ReplayResult",
    "RunSample",
    "SchedulerConnectionError",
    "SkippedLine",
    "build_report",
    "campaign_from_dict",
    "compare_metrics",
    "compare_results",
    "describe_campaigns",
    "execute_task",
    "expand_path",
    "get_path",
    "list_campaigns",
    "load_campaign",
    "make_executor",
    "parse_path",
    "parse_run_id",
    "read_results",
    "replay",
    "row_metrics",
    "run_campaign",
    "run_simulation",
    "set_path",
    "summarize",
    "wilson_interval",
    "write_report",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'omnifault.campaign' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
