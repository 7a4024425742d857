# python -m fingan.report report.sweep_dir=multirun/<date>/<time>   (or report.inputs=[run_dir,...])
# Reads every grasps.parquet below the inputs and writes Tables I-III, the statistics, Figure 3 and a
# README into report.out_dir (default: this run's own output folder, beside its run.json). The
# committed reports/ is only written when named: report.out_dir=reports (make run's pipeline does).
defaults:
  - profile: default
  - /schema/report@report   # typed: fingan.schemas.ReportOptions
  - ranking: default       # rank_by=execution's limits (conf/ranking/default.yaml)
  - _self_

seed: 0
output_dir: null        # run.json folder when called in process (fingan.runtime.output_dir)

report:
  inputs: []            # evaluation run folders (or grasps.parquet files, or folders searched recursively)
  sweep_dir: null       # a sweep folder, searched recursively for grasps.parquet
  sim_inputs: []        # Table III: grasps_sim.parquet files of `python -m fingan.simulate` (or folders holding them)
  pick_inputs: []       # `python -m fingan.pick` run folders: joined into a pick report (Table III in the paper's form, Figure 1) of its own (no report.inputs then)
  out_dir: null         # null = this run's output folder (Hydra's run dir, or output_dir in process); relative: the working directory
  top_k: 10             # per object: mean of its top_k grasps by rank_by over all views (the paper: 10)
  rank_by: epsilon      # epsilon (Ferrari-Canny) | execution (only grasps within ranking.max_penetration_mm: the top-level ranking group) | legacy_epsilon
  alpha: 0.001          # decision level of every test (the paper's)
  zero_method: wilcox   # wilcox (drop zero differences) | pratt | zsplit, see fingan.report.stats
  min_pairs: 5          # fewer pairs: p = nan with the reason
  baseline: annealing
  extra_baselines: [heuristic, untrained]  # also compared: Table I tests the treatment against each (a p column), Table II shows them as reference rows
  treatment: multifingan
  ablation_method: multifingan
  full_variant: none    # the full model's loss-ablation name
  table1_metrics: [epsilon, legacy_epsilon, interpenetration_cm3, penetration_depth_mm, time_s, force_closure_rate]
  test_metrics: [epsilon, legacy_epsilon, interpenetration_cm3, time_s]
  ablation_metrics: [epsilon, legacy_epsilon, interpenetration_cm3]
  ablation_test_metrics: [epsilon, interpenetration_cm3]
  figures: true
  hist_bins: 20
  n_picture_objects: 3  # best-grasp pictures (needs fingan.hand.draw.draw_grasp)
  check_summary: true   # compare each run's summary.csv with the recomputed means (notes only)
