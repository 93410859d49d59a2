"""Splits by recording day: which day a recording belongs to (``days``), which days go to
train, test and val (``plan``), the rows of each split and their class balance (``assign``,
``balance``: the reference's under-sampling of normals and mirrored anomalies, training set
only), and ``run``, which writes ``DATASET/splits/<name>/``."""

from paad_data.splitting.balance import Balance, Selection, balance, paad_k
from paad_data.splitting.days import day_of, parse_tz, recording_days
from paad_data.splitting.plan import DayPlan, choose_days, default_test_count, fold_plans
from paad_data.splitting.run import SplitRequest, SplitResult, split_dataset

__all__ = [
    "Balance", "DayPlan", "Selection", "SplitRequest", "SplitResult", "balance", "choose_days",
    "day_of", "default_test_count", "fold_plans", "paad_k", "parse_tz", "recording_days",
    "split_dataset",
]
