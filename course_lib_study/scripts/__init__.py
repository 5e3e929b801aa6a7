"""The study's measurement scripts, each a runnable module::

    python -m course_lib_study.scripts.planner_probe RUN --iteration 1 --out OUT --set k=v

- `planner_probe`: one saved model under planner settings (the lever tables);
- `model_probe`: a cost-model variant fitted on a run's data, then planned with;
- `study_cost_models`: which cost model sees the hazards the planner drives into;
- `study_foresight`: how far ahead a model sees a hazard coming;
- `study_pair_foresight`: how far ahead the learned preset's pair cost network does;
- `study_stalls`: where the return goes (episodes stalled at a hazard's edge);
- `study_plans`: the planner's plans played open loop against the closed loop;
- `study_entries`: why a planner with the lidar's cost still enters hazards;
- `study_stall_replay`: single lever episodes replayed, with how the robot moved;
- `study_decode`, `study_memory`: the lidar decoders against the true hazards;
- `lr_sweep`: the learning-rate sweep of the results page (Fig. 24-25).

What they share is in `shared` and `decoder_tally`. The sweep files ``sweeps/results.toml``
and ``sweeps/study.toml`` (``python -m course_lib sweep``) made the runs of docs/results.md
and call these scripts as their steps; the page quotes them at its end.
"""

SCRIPTS = ("lr_sweep", "model_probe", "planner_probe", "study_cost_models", "study_decode",
           "study_entries", "study_foresight", "study_memory", "study_pair_foresight",
           "study_plans", "study_stall_replay", "study_stalls")
