"""The evaluation protocol (`python -m fingan.evaluate`): grasps from a method on a dataset's
objects, scored, ranked, summarised and logged.

`run_evaluate(cfg, out_dir=None)` is the command; `GRASP_COLUMNS` the exact `grasps.parquet`
schema; `rank_per_view` and `summarize` the ranking and the per-object top-k summary.
"""

from .protocol import (
    EVALUATE_OUTPUTS,
    GRASP_COLUMNS,
    SUMMARY_COLUMNS,
    AnnealingMethod,
    MultiFinGANMethod,
    evaluation_inputs,
    evaluation_objects,
    make_method,
    object_seed,
    rank_per_view,
    run_evaluate,
    summarize,
)

__all__ = ["EVALUATE_OUTPUTS", "GRASP_COLUMNS", "SUMMARY_COLUMNS", "AnnealingMethod", "MultiFinGANMethod", "evaluation_inputs", "evaluation_objects",
           "make_method", "object_seed", "rank_per_view", "run_evaluate", "summarize"]
