"""Monte Carlo campaigns: campaign files, the trial factory, a local process pool or a Dask cluster, the report.

    >>> from flexarm import sweep
    >>> campaign = sweep.load_campaign("campaigns/default.toml")     # doctest: +SKIP
    >>> done = sweep.run_campaign(campaign, "out/sweep", workers=2)   # doctest: +SKIP
    >>> summary = sweep.write_report(done.rows, "out/sweep")          # doctest: +SKIP

``campaign`` (the file format, seeds, validation), ``trial`` (one trial: build, run, score), ``execute``
(pool / Dask, rows stored as they arrive, resumable), ``store`` (the SQLite store that holds one campaign's
rows, checked row by row; ``trials.csv`` is its export), ``report`` (Wilson intervals, summary, figure).
The baselines a campaign compares live in ``flexarm.adapt.baselines``.
"""

from . import campaign, execute, report, store, trial
from .campaign import CONTROLLERS, PARAMETERS, Campaign, CampaignError, Trial, load_campaign, parse_campaign
from .execute import CampaignRun, check_scheduler, read_rows, run_campaign
from .report import format_table, summarize, wilson_interval, write_report
from .store import CampaignStore, StoreError
from .trial import make_trial_controller, run_trial

__all__ = [
    "CONTROLLERS",
    "PARAMETERS",
    "Campaign",
    "CampaignError",
    "CampaignRun",
    "CampaignStore",
    "StoreError",
    "Trial",
    "campaign",
    "check_scheduler",
    "execute",
    "format_table",
    "load_campaign",
    "make_trial_controller",
    "parse_campaign",
    "read_rows",
    "report",
    "run_campaign",
    "run_trial",
    "store",
    "summarize",
    "trial",
    "wilson_interval",
    "write_report",
]
