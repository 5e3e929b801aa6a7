#!/usr/bin/env bash
# The study's planner levers (the study's section of docs/results.md): every setting over
# the same three fixed models, so the differences are the planner's alone. Resumable (settings
# already in levers.jsonl are skipped). About 5 min per setting and seed on one core.
#   bash course_lib_study/scripts/study_levers.sh               # every setting below
#   bash course_lib_study/scripts/study_levers.sh "" horizon=5  # only these (k=v,k=v;
#                                                               # "" = unchanged)
#   RUNS="a b c" ITER=2 OUT=levers_nearest.jsonl \
#     bash course_lib_study/scripts/study_levers.sh ...         # another group of models,
#                                                               # its own table
set -uo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ROOT=${ROOT:-runs/study}
export OMP_WAIT_POLICY=PASSIVE
# The planner levers over the iteration-1 models of the three best-preset Car seeds
# (50,000 random steps each), 10 episodes per seed and setting, on the same episode seeds:
# horizon, K, random shooting at CEM's model-evaluation budget (400 x 4), robust CEM,
# feasibility-first elites and a larger penalty.
LEVERS=(""  # in order of interest, so that a cut-off run has the most telling rows
  "planner=rs,samples=1600" "horizon=5" "planner=rce,cost_threshold=0.5"
  "objective=feasibility,cost_threshold=0.5" "horizon=15" "cost_penalty=10" "samples=100")
[ $# -gt 0 ] && LEVERS=("$@")
RUNS=${RUNS:-car_heads_s0 car_best_s1 car_best_s2}
ITER=${ITER:-1}
OUT=${OUT:-levers.jsonl}
for setting in "${LEVERS[@]}"; do
  for name in $RUNS; do
    [ -f "$ROOT/$name/checkpoints/iter_$(printf %03d "$ITER").pt" ] || continue
    $PY -m course_lib_study.scripts.planner_probe "$ROOT/$name" --iteration "$ITER" --episodes 10 \
      --out "$ROOT/$OUT" --set "$setting" >> "$ROOT/${OUT%.jsonl}.log" 2>&1
  done
done
