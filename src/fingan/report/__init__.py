"""The report stage: Tables I–III, statistics, Figure 3 and reports/README.md from evaluation outputs.

`run_report(cfg)` (the `python -m fingan.report` command), `build_report(df, runs, out_dir, options)`
(in memory), and the statistics in `fingan.report.stats`.
"""

from .build import ReportOptions, ReportResult, build_report, run_report
from .stats import WilcoxonResult, benjamini_hochberg, wilcoxon_signed_rank, wilson_interval

__all__ = [
    "ReportOptions",
    "ReportResult",
    "build_report",
    "run_report",
    "WilcoxonResult",
    "benjamini_hochberg",
    "wilcoxon_signed_rank",
    "wilson_interval",
]
