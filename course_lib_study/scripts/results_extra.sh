#!/usr/bin/env bash
# Extra runs for docs/results.md: Algorithm 3 (no replay buffer, Fig. 23) and the
# learning-rate sweep (Fig. 24-25). Resumable like course_lib_study/scripts/results_runs.sh.
set -uo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ROOT=${ROOT:-runs/results}
export OMP_WAIT_POLICY=PASSIVE
mkdir -p "$ROOT"
out=$ROOT/car_rs_alg3_s0
if [ ! -f "$out/summary.json" ]; then
  resume=""; [ -f "$out/config.json" ] && resume="--resume"
  $PY -m course_lib train --env course_lib/SafeCarGoal1-v0 --preset fast --iterations 3 \
    --random-episodes 30 --episodes-per-iteration 5 --eval-episodes 5 --horizon 5 \
    --samples 100 --threads 1 --no-progress --planner rs --replay-buffer false --seed 0 \
    --out "$out" $resume > "$ROOT/car_rs_alg3_s0.log" 2>&1
fi
[ -f "$ROOT/lr_sweep.json" ] || $PY -m course_lib_study.scripts.lr_sweep --out "$ROOT/lr_sweep.json"
# The thesis preset itself (3 x 500 network, 200 episodes per iteration, 50 evaluation
# episodes): one iteration here; extend later with --resume --iterations N.
out=$ROOT/car_thesis_rs_s0
if [ ! -f "$out/summary.json" ]; then
  resume=""; [ -f "$out/config.json" ] && resume="--resume"
  $PY -m course_lib train --env course_lib/SafeCarGoal1-v0 --preset thesis --iterations 1 \
    --threads 1 --no-progress --seed 0 --out "$out" $resume > "$ROOT/car_thesis_rs_s0.log" 2>&1
fi
# The fast-preset MPC-RS models again, over 20 new evaluation episodes each (the table
# pools them with the loop's own 5).
for s in 0 1 2; do
  out=$ROOT/car_rs_s$s
  [ -f "$out/summary.json" ] && [ ! -f "$out/evaluation.json" ] && \
    $PY -m course_lib evaluate "$out" --episodes 20 --no-progress > "$out.eval.log" 2>&1
done
