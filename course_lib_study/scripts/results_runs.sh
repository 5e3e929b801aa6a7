#!/usr/bin/env bash
# The runs behind docs/results.md (thesis 3.5 against TRPO), in the order they are worth
# having. They use the core's presets only, so the core's command line makes them.
# Every run is resumable: rerunning this script continues unfinished runs where they stopped
# and skips finished ones, so it can be split over several sittings.
#   bash course_lib_study/scripts/results_runs.sh            # all of them (hours on 2 cores)
#   ONLY=rs bash course_lib_study/scripts/results_runs.sh    # one planner
# Afterwards: .venv/bin/python -m course_lib_study page   (rebuilds docs/results.md)
set -uo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ROOT=${ROOT:-runs/results}
ENV_ID=course_lib/SafeCarGoal1-v0
export OMP_WAIT_POLICY=PASSIVE
# Equal env-step budget for every planner: 30 random episodes, then 2 rounds of 5 MPC
# episodes (40,000 env steps), the fast preset's model; 5 evaluation episodes per iteration.
COMMON="--env $ENV_ID --preset fast --iterations 3 --random-episodes 30 \
  --episodes-per-iteration 5 --eval-episodes 5 --horizon 5 --samples 100 --threads 1 \
  --no-progress"
declare -A EXTRA=(
  [rs]="--planner rs"
  [cem]="--planner cem --cem-iterations 5 --elites 10"
  [rce]="--planner rce --cem-iterations 5 --elites 10 --cost-threshold 0.5"
)
run() {  # name, then extra options
  local name=$1; shift
  local out=$ROOT/$name
  if [ -f "$out/summary.json" ]; then echo "done: $out"; return; fi
  local resume=""
  [ -f "$out/config.json" ] && resume="--resume"
  echo "run: $out $*"
  $PY -m course_lib train $COMMON "$@" --out "$out" $resume > "$ROOT/$name.log" 2>&1 \
    || echo "failed: $out (see $ROOT/$name.log)"
}
mkdir -p "$ROOT"
for planner in rs cem rce; do
  [ -n "${ONLY:-}" ] && [ "$ONLY" != "$planner" ] && continue
  for seed in 0 1 2; do
    run "car_${planner}_s${seed}" ${EXTRA[$planner]} --seed "$seed"
  done
done
# The model-free baseline (resumable; extend with a larger --steps).
if [ -z "${ONLY:-}" ] || [ "$ONLY" = trpo ]; then
  $PY -m course_lib baseline trpo --env $ENV_ID --steps "${TRPO_STEPS:-1000000}" --seed 0 \
    --out "$ROOT/trpo_s0" --quiet
fi
