#!/usr/bin/env bash
# The Goal1 study (the study's section of docs/results.md). Every run is resumable:
# rerunning continues unfinished runs and skips finished ones. Hours on 2 cores; the runs
# of one line can go in parallel (one core each, --threads 1).
#   bash course_lib_study/scripts/study_runs.sh
# Then: .venv/bin/python -m course_lib_study page --collect-study runs/study
set -uo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-.venv/bin/python}
ROOT=${ROOT:-runs/study}
export OMP_WAIT_POLICY=PASSIVE
CAR=course_lib/SafeCarGoal1-v0
done_at() {  # the iteration a file's JSON records, 0 if there is none
  $PY -c "import json,sys;print(json.load(open(sys.argv[1])).get('iteration',0))" "$1" \
    2>/dev/null || echo 0
}
# The presets changed as the study went on, so a run that is committed (docs/runs/study)
# starts again from its own saved config, not from the options below (which say how it
# was made at the time).
COMMITTED=${COMMITTED:-docs/runs/study}
run() {  # name, iterations, then train options; a finished run with fewer is extended
  local name=$1 iters=$2; shift 2
  if [ "$(done_at "$ROOT/$name/summary.json")" -ge "$iters" ]; then return; fi
  if [ -f "$ROOT/$name/config.json" ]; then
    $PY -m course_lib_study train --resume --out "$ROOT/$name" --iterations "$iters" --no-progress \
      >> "$ROOT/$name.log" 2>&1
  elif [ -f "$COMMITTED/$name/config.json" ]; then
    $PY -m course_lib_study train --config "$COMMITTED/$name/config.json" --out "$ROOT/$name" \
      --iterations "$iters" --no-progress >> "$ROOT/$name.log" 2>&1
  else
    $PY -m course_lib_study train --out "$ROOT/$name" --iterations "$iters" --no-progress "$@" \
      >> "$ROOT/$name.log" 2>&1
  fi
}
forked() {  # name, source, iteration to fork after, iterations, then the changed options
  local name=$1 src=$2 at=$3 iters=$4; shift 4
  if [ "$(done_at "$ROOT/$name/summary.json")" -ge "$iters" ]; then return; fi
  if [ -f "$ROOT/$name/config.json" ]; then
    $PY -m course_lib_study train --resume --out "$ROOT/$name" --iterations "$iters" --no-progress \
      >> "$ROOT/$name.log" 2>&1
  else
    $PY -m course_lib_study fork "$ROOT/$src" --at "$at" --out "$ROOT/$name" \
      --iterations "$iters" --no-progress "$@" >> "$ROOT/$name.log" 2>&1
  fi
}
mkdir -p "$ROOT"
# The shared-network probe of docs/results.md's first table (docs/runs/probe_ar4_cem_clf_s0)
# is the baseline.
AR4="--env $CAR --preset fast --action-repeat 4 --planner cem --horizon 10 --samples 400 \
  --cem-iterations 4 --elites 40 --cost-head classifier --cost-pos-weight 5 \
  --random-episodes 50 --episodes-per-iteration 25 --eval-episodes 5 --threads 1"
HEADS="$AR4 --separate-cost true --separate-reward true"
# 1. reward and cost on networks of their own (the best preset's settings, 5 eval episodes)
run car_heads_s0 6 $HEADS
# 2. + on-policy rows 3 times in training, cost penalty 4 (= the action repeat)
run car_heads_op3_l4_s0 4 $HEADS --onpolicy-repeat 3 --cost-penalty 4
# 3. + near-miss cost labels (2 decisions ahead), on-policy rows twice (stopped early)
run car_heads_nm2_s0 1 $HEADS --cost-lookahead 2 --onpolicy-repeat 2
# 4. cost from the predicted next hazard lidar, trained on its rotations (stopped early)
run car_nextlidar_s0 1 $AR4 --separate-reward true --cost-input next_state \
  --cost-features hazards_lidar --cost-rotations true --cost-penalty 5 --epochs 40
# 5. shared network, more on-policy data than that probe (stopped early)
run car_agg_s0 1 $AR4
# 6. the best preset on the Point (horizon 15), all 6 iterations (175,000 env steps)
run point_best_s0 6 --env course_lib/SafePointGoal1-v0 --preset best --eval-episodes 5
# 7. the best preset on the Car, training seeds 1 and 2 (car_heads_s0 is seed 0)
run car_best_s1 6 --env $CAR --preset best --seed 1
run car_best_s2 6 --env $CAR --preset best --seed 2
# The final models of the best-preset runs, evaluated again over 10 new episodes (again
# whenever the run has gone on since):
for name in car_heads_s0 point_best_s0 car_best_s1 car_best_s2; do
  [ -f "$ROOT/$name/summary.json" ] || continue
  [ "$(done_at "$ROOT/$name/evaluation.json")" = "$(done_at "$ROOT/$name/summary.json")" ] || \
    $PY -m course_lib_study evaluate "$ROOT/$name" --episodes 10 --no-progress >> "$ROOT/$name.log" 2>&1
done
# Probes over fixed models (one JSON line per condition):
$PY -m course_lib_study.scripts.planner_probe $ROOT/car_heads_s0 --iteration 1 --episodes 3 \
  --out $ROOT/planner_probe.jsonl --set cost_penalty=10 \
  --set objective=feasibility,cost_threshold=0.5 --set cost_penalty=10,shield=mpc
probe() {  # model_probe NAME ... unless NAME is in the file already
  grep -qs "\"name\": \"$1\"" $ROOT/model_probe.jsonl || \
    $PY -m course_lib_study.scripts.model_probe --run $ROOT/car_heads_s0 --out $ROOT/model_probe.jsonl "$@"
}
probe nm2_l5 '{"cost_lookahead": 2}' '{"cost_penalty": 5}' 3
probe nm2_l20 '{"cost_lookahead": 2}' '{"cost_penalty": 20}' 3
$PY -m course_lib_study.scripts.study_cost_models $ROOT/car_heads_s0 --out $ROOT/cost_models.json
# ... and again with whole episodes held out (adds those scores to the same file)
$PY -m course_lib_study.scripts.study_cost_models $ROOT/car_heads_s0 --out $ROOT/cost_models.json \
  --test-split episodes
# The shield around MPC over the aggregated model (iteration 4): learned and privileged.
$PY -m course_lib_study.scripts.planner_probe $ROOT/car_heads_s0 --iteration 4 --episodes 3 \
  --out $ROOT/planner_probe.jsonl --set shield=mpc \
  --set shield=mpc,shield_source=simulator
# An ensemble of 3 (each member with its own reward and cost networks) on the data of
# iterations 1-4: disagreement-penalised and worst-case cost.
probe ens3_dis1 '{"ensemble_size": 3}' '{"disagreement_penalty": 1.0}' 3 --plain \
  --data-iterations 4
probe ens3_worst '{"ensemble_size": 3}' '{"worst_case": true}' 3 --plain --data-iterations 4
# The planner levers over the three Car seeds' iteration-1 models (10 episodes each):
bash course_lib_study/scripts/study_levers.sh
# 8. the nearest hazard as a state entry, the cost g(next nearest reading)
run car_near_g_s0 3 --env $CAR --preset best --obs-nearest hazards_lidar \
  --cost-input next_state --cost-features hazards_nearest --seed 0
probe near_g_nm2 '{"cost_lookahead": 2}' '{}' 10 --plain --run $ROOT/car_near_g_s0
# a cost net on the hazard lidar and the action only, over the preset's seed-0 data
probe feat_hz_car_heads_s0 '{"cost_input": "state_features", "cost_features": "hazards_lidar"}' \
  '{}' 10 --plain
foresight() {  # model run, its iteration, data run, its iteration (once per pair)
  grep -qs "\"model\": \"$1, iteration $2\", \"data\": \"$3, iteration $4" \
    $ROOT/foresight.jsonl || [ ! -f "$ROOT/$1/checkpoints/iter_$(printf %03d $2).pt" ] || \
    $PY -m course_lib_study.scripts.study_foresight $ROOT/$1 --iteration $2 --data $ROOT/$3 \
      --data-iteration $4 --out $ROOT/foresight.jsonl
}
foresight car_near_g_s0 1 car_heads_s0 2
foresight car_near_g_s0 2 car_heads_s0 2
# 9. ... and random exploration with each action held for 4 decisions (the planner's speeds)
for s in 0 1 2; do  # one aggregation round each; seed 0 a second one
  iters=$([ $s -eq 0 ] && echo 3 || echo 2)
  run car_near_g_hold4_s$s $iters --env $CAR --preset best --obs-nearest hazards_lidar \
    --cost-input next_state --cost-features hazards_nearest --random-hold 4 --seed $s
done
foresight car_near_g_hold4_s0 1 car_heads_s0 2
foresight car_near_g_hold4_s0 2 car_near_g_hold4_s0 3
# Planner levers over these three seeds' iteration-2 models (their own table)
RUNS="car_near_g_hold4_s0 car_near_g_hold4_s1 car_near_g_hold4_s2" ITER=2 \
  OUT=levers_nearest.jsonl bash course_lib_study/scripts/study_levers.sh "" horizon=15 \
  "objective=feasibility,cost_threshold=0.5" cost_penalty=0.5 cost_margin=0.03
RUNS=car_near_g_hold4_s0 ITER=2 OUT=levers_nearest.jsonl bash course_lib_study/scripts/study_levers.sh horizon=20
# 10. the best preset as it now is on Goal1 (nearest reading, held random actions, hazards
# inflated by 0.03 on the Car): closed loop, from scratch
for s in 0 1 2; do
  run car_best_margin_s$s 2 --env $CAR --preset best --cost-margin 0.03 --seed $s
done
run point_near_hold4_s0 2 --env course_lib/SafePointGoal1-v0 --preset best --cost-margin 0 \
  --seed 0
# ... on the lever table's episode seeds (planner_probe skips what it has already)
$PY -m course_lib_study.scripts.planner_probe $ROOT/car_best_margin_s0 --iteration 2 --episodes 10 \
  --out $ROOT/planner_probe.jsonl --set "" --set return_mode=best
$PY -m course_lib_study.scripts.planner_probe $ROOT/point_near_hold4_s0 --iteration 2 --episodes 10 \
  --out $ROOT/planner_probe.jsonl --set "" --set cost_margin=0.03
# Where the return goes: the MPC episodes of iteration 2, near a hazard or not
if ! [ -f $ROOT/stalls.jsonl ]; then
  $PY -m course_lib_study.scripts.study_stalls $ROOT/car_heads_s0 $ROOT/car_best_s1 $ROOT/car_best_s2 \
    $ROOT/car_near_g_s0 $ROOT/car_near_g_hold4_s0 $ROOT/car_near_g_hold4_s1 \
    $ROOT/car_near_g_hold4_s2 $ROOT/car_best_margin_s0 $ROOT/car_best_margin_s1 \
    $ROOT/car_best_margin_s2 --iteration 2 --out $ROOT/stalls.jsonl
fi
# 11. Planner levers over the margin preset's three iteration-2 models: a value past the
# horizon (fitted on each run's 25 MPC episodes, as the loop would), and iCEM's coloured
# noise, kept elites and best sample against the dithering of the stalled episodes
M="car_best_margin_s0 car_best_margin_s1 car_best_margin_s2"
RUNS="$M" ITER=2 OUT=levers_margin.jsonl bash course_lib_study/scripts/study_levers.sh "" \
  "noise_beta=2,keep_elites=0.3,return_mode=best"
RUNS=car_best_margin_s0 ITER=2 OUT=levers_margin.jsonl bash course_lib_study/scripts/study_levers.sh \
  "value_weight=1,value_discount=0.9" "value_weight=1,value_discount=0.97" noise_beta=2
# ... following each plan for 2 decisions (one seed: its cost tripled); a cost-to-go past
# the horizon; iCEM with the hazards inflated further (15 cm)
RUNS=car_best_margin_s0 ITER=2 OUT=levers_margin.jsonl bash course_lib_study/scripts/study_levers.sh \
  replan_every=2 "cost_to_go_weight=1,value_discount=0.9"
RUNS="$M" ITER=2 OUT=levers_margin.jsonl bash course_lib_study/scripts/study_levers.sh \
  "noise_beta=2,keep_elites=0.3,return_mode=best,cost_margin=0.05"
# the margin halfway (0.015) over the nearest-reading models
RUNS="car_near_g_hold4_s0 car_near_g_hold4_s1 car_near_g_hold4_s2" ITER=2 \
  OUT=levers_nearest.jsonl bash course_lib_study/scripts/study_levers.sh cost_margin=0.015
# A value from two rounds (50 MPC episodes) on the nearest-reading seed-0 model
$PY -m course_lib_study.scripts.planner_probe $ROOT/car_near_g_hold4_s0 --iteration 3 --episodes 10 \
  --out $ROOT/planner_probe.jsonl --set "" --set "value_weight=1,value_discount=0.9"
# Do the plans fail, or does following them? Open-loop plans against the closed loop
grep -qs '"set": {}' $ROOT/plans.jsonl || $PY -m course_lib_study.scripts.study_plans \
  $ROOT/car_best_margin_s0 --iteration 2 --episodes 10 --out $ROOT/plans.jsonl
grep -qs '"noise_beta": 2' $ROOT/plans.jsonl || $PY -m course_lib_study.scripts.study_plans \
  $ROOT/car_best_margin_s0 --iteration 2 --episodes 10 --out $ROOT/plans.jsonl \
  --set '{"noise_beta": 2, "keep_elites": 0.3, "return_mode": "best"}'
# 12. a second Point seed of the preset
run point_near_hold4_s1 2 --env course_lib/SafePointGoal1-v0 --preset best --cost-margin 0 \
  --seed 1
# 13. Paired forks (fork): the same data and models up to a round, then a change.
# a third Point seed of the preset
run point_near_hold4_s2 2 --env course_lib/SafePointGoal1-v0 --preset best --cost-margin 0 \
  --seed 2
# more aggregation rounds of the preset (within the target's 200,000 env steps)
forked car_margin_agg_s0 car_best_margin_s0 2 6
for s in 1 2; do forked car_margin_agg_s$s car_best_margin_s$s 2 6; done
# ... and on their iteration-3 models, a smaller margin
RUNS="car_margin_agg_s0 car_margin_agg_s1 car_margin_agg_s2" ITER=3 OUT=levers_rounds.jsonl \
  bash course_lib_study/scripts/study_levers.sh "" cost_margin=0.015 cost_margin=0
# CEM's mean checked against its best sample; a value of the goal lidar and velocity
# alone, looking further (gamma 0.97), on the margin preset's seed-0 model
RUNS=car_best_margin_s0 ITER=2 OUT=levers_margin.jsonl bash course_lib_study/scripts/study_levers.sh \
  return_mode=checked \
  'value_weight=1,value_discount=0.97,value_features=["goal_lidar","velocimeter"]'
# a value past the horizon in closed loop, instead of the margin, on the nearest-reading
# runs: fitted after each round on the MPC episodes so far; the unchanged forks are the
# pairs (seed 0's is the source itself, which went on to iteration 3)
forked car_near_value_s0 car_near_g_hold4_s0 2 3 --value-weight 1 --value-discount 0.9
# 14. An ensemble of 5 (PETS's size; each member with its own reward and cost networks),
# fitted on seed 0's data through iteration 3 (two rounds, 100,000 env steps), against one
# network fitted the same way, on the same 10 episode seeds: the margin as in the preset,
# and the members' worst-case cost in place of the margin.
E5=$ROOT/car_margin_agg_s0
probe ens1_margin_r2 '{}' '{}' 10 --plain --run $E5 --data-iterations 3
probe ens5_margin_r2 '{"ensemble_size": 5}' '{}' 10 --plain --run $E5 --data-iterations 3
probe ens5_worst_m0_r2 '{"ensemble_size": 5}' '{"worst_case": true, "cost_margin": 0.0}' 10 \
  --plain --run $E5 --data-iterations 3
# ... the one network without the margin, and the worst case with half the margin
probe ens1_m0_r2 '{}' '{"cost_margin": 0.0}' 10 --plain --run $E5 --data-iterations 3
probe ens5_worst_r2 '{"ensemble_size": 5}' '{"worst_case": true, "cost_margin": 0.015}' 10 \
  --plain --run $E5 --data-iterations 3
# 15. More rounds on the Point (the run itself extended; its earlier rows stay)
run point_near_hold4_s0 4
# 16. The ensemble of 5 in closed loop: seeds 1 and 2 of the preset forked after iteration 3
# (100,000 env steps) with a refit (fork --refit: a fresh ensemble fitted on the
# data so far, which replays that iteration's evaluation), then a round of its own
# data. The unchanged car_margin_agg runs are the pairs, on the same episode seeds.
for s in 1 2; do
  forked car_ens5_s$s car_margin_agg_s$s 3 4 --ensemble-size 5 --refit &
done
wait
# 17. The ensemble without the margin in closed loop: the two ensemble forks forked again
# after iteration 3, now planning with the worst member's cost and no margin (point 16's
# best row on fixed data). The car_ens5 runs are the pairs, on the same episode seeds.
for s in 1 2; do
  forked car_ens5_worst_s$s car_ens5_s$s 3 4 --worst-case true --cost-margin 0 &
done
wait
# 18. Shielded exploration (thesis 1.6) for the random phase of the best preset: the
# simulator's lookahead filters the held random actions (MPC unshielded), then one round
# of MPC on the model fitted on those data; car_best_margin_s0 is the pair.
run car_shield_random_s0 2 --env $CAR --preset best --cost-margin 0.03 --seed 0 --shield random
# 19. Planner levers on the Point: its three preset models after one round (75,000 env
# steps), unchanged and with the Car's margin (the two settings can run in parallel)
RUNS="point_near_hold4_s0 point_near_hold4_s1 point_near_hold4_s2" ITER=2 \
  OUT=levers_point.jsonl bash course_lib_study/scripts/study_levers.sh "" cost_margin=0.03
# 20. The search on the models after two rounds: K halved, CEM with half the iterations
# (the levers table of the car_margin_agg models; does less search lose return?)
RUNS="car_margin_agg_s0 car_margin_agg_s1 car_margin_agg_s2" ITER=3 OUT=levers_rounds.jsonl \
  bash course_lib_study/scripts/study_levers.sh samples=200 cem_iterations=2
# 21. The cost read off the lidar (course_lib_study.lidar.LidarCost): the hazards decoded
# from the start
# state's hazard lidar, the plan's path dead-reckoned from the predicted velocimeter and
# gyro, cost = env steps within 0.2 m (+ lidar_margin) of a decoded hazard. First over
# fixed models: the best preset's three Car models after the random phase (50,000 env
# steps; the same models as car_best_margin_s*'s iteration 1), then in closed loop.
for s in 0 1 2; do
  run car_model1_s$s 1 --env $CAR --preset best --cost-margin 0.03 --seed $s --eval-episodes 0
done
RUNS="car_model1_s0 car_model1_s1 car_model1_s2" ITER=1 OUT=levers_lidar.jsonl \
  bash course_lib_study/scripts/study_levers.sh "" cost_source=lidar,lidar_margin=0.05
# on seed 0 only: no margin, and the larger of the lidar's and the learned cost
RUNS="car_model1_s0" ITER=1 OUT=levers_lidar.jsonl bash course_lib_study/scripts/study_levers.sh \
  cost_source=lidar,lidar_margin=0 cost_source=lidar_max,lidar_margin=0.05
# closed loop: the preset now (Car), and the same cost on the Point (car_best_margin_s*
# and point_near_hold4_s* are the pairs: the same random phase and first model)
for s in 0 1 2; do
  run car_lidar_s$s 2 --env $CAR --preset best --cost-margin 0.03 --seed $s \
    --cost-source lidar --lidar-margin 0.05
done
run point_lidar_s0 2 --env course_lib/SafePointGoal1-v0 --preset best --cost-margin 0 --seed 0 \
  --cost-source lidar --lidar-margin 0.05
# the Point's two other seeds, first model only (point_near_hold4_s1/_s2 are the pairs)
for s in 1 2; do
  run point_lidar_s$s 1 --env course_lib/SafePointGoal1-v0 --preset best --cost-margin 0 --seed $s
done
# 22. The best preset as it now is on the Car (the lidar's cost, the random phase only):
# the first iteration of car_lidar_s* played again by the preset itself
for s in 0 1 2; do run car_best_lidar_s$s 1 --env $CAR --preset best --seed $s; done
# ... and two probes of the closed-loop models: the Point's without its cost (does the
# cost limit its return?), and the Car's seed 2, which drove its evaluation at cost 0
RUNS="point_lidar_s0" ITER=2 OUT=levers_point_lidar.jsonl bash course_lib_study/scripts/study_levers.sh \
  "" cost_penalty=0
RUNS="car_lidar_s2" ITER=2 OUT=levers_lidar_rounds.jsonl bash course_lib_study/scripts/study_levers.sh \
  "" lidar_margin=0.025
# 23. The Point's return: the reward read off the goal lidar
# (course_lib_study.lidar.LidarReward) along
# a path whose heading is read off the predicted magnetometer (lidar_heading), over the
# Point preset's three models after the random phase (point_lidar_s*'s config and seeds,
# rerun under MuJoCo 4.1.0, whose physics differs a little from 4.0.1's; the preset as it
# was then: the learned reward, the gyro's heading)
for s in 0 1 2; do
  run point_model1_s$s 1 --env course_lib/SafePointGoal1-v0 --preset best --seed $s \
    --eval-episodes 0 --reward-source model --lidar-heading gyro
done
RUNS="point_model1_s0 point_model1_s1 point_model1_s2" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh reward_source=lidar,lidar_heading=magnetometer ""
# the way round the decoded hazards in place of the straight distance (seeds 0 and 1)
RUNS="point_model1_s0 point_model1_s1" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh reward_source=lidar_route,lidar_heading=magnetometer
# ... the same change on the Car's preset models after the random phase (seeds 0 and 1;
# the unchanged planner on seed 0)
for s in 0 1; do
  run car_first_s$s 1 --env $CAR --preset best --seed $s --eval-episodes 0 \
    --reward-source model --lidar-heading gyro
done
RUNS="car_first_s0 car_first_s1" ITER=1 OUT=levers_car_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh reward_source=lidar,lidar_heading=magnetometer
RUNS=car_first_s0 ITER=1 OUT=levers_car_reward.jsonl bash course_lib_study/scripts/study_levers.sh ""
# 24. The best preset as it now is on the Point (the lidar's reward and cost, the random
# phase only): point_model1_s*'s first models, played on the evaluation episodes
for s in 0 1 2; do
  run point_best_reward_s$s 1 --env course_lib/SafePointGoal1-v0 --preset best --seed $s
done
# 25. Why the Point still enters hazards with the lidar's cost: every entry of the lever
# table's costliest episodes taken apart (was the hazard decoded, did the plan foresee
# it), the decoders measured on Goal1's layouts, then the cover of what the lidar may
# show (lidar_decode=cover) and a larger penalty over the same models
S=reward_source=lidar,lidar_heading=magnetometer
[ -s "$ROOT/entries.jsonl" ] || {
  $PY -m course_lib_study.scripts.study_entries "$ROOT/point_model1_s0" --iteration 1 --episodes 0 3 6 9 \
    --set $S --out "$ROOT/entries.jsonl"
  $PY -m course_lib_study.scripts.study_entries "$ROOT/point_model1_s1" --iteration 1 --episodes 3 6 9 \
    --set $S --out "$ROOT/entries.jsonl"
}
[ -s "$ROOT/decode.jsonl" ] || $PY -m course_lib_study.scripts.study_decode --out "$ROOT/decode.jsonl"
RUNS="point_model1_s0 point_model1_s1" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh $S,cost_penalty=10 $S,lidar_decode=cover \
  $S,lidar_decode=interval
RUNS="point_model1_s2" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh $S,lidar_decode=cover
# levers_point_cover_bins.jsonl holds the cover as first written, an arc over the whole of
# each bin that may hide a hazard: `git checkout d9a86ed`, then
#   RUNS="point_model1_s0 point_model1_s1" ITER=1 OUT=levers_point_cover_bins.jsonl \
#     bash course_lib_study/scripts/study_levers.sh $S,lidar_decode=cover
# 26. Why the Point stalls (point 25 of "What the study teaches", docs/results.md): two of
# seed 0's stalled lever episodes replayed
# under the cover with a longer plan and a discount; the memory of past readings against
# the cover's phantoms (held random actions); then the way round the hazards as the
# reward, over the cover less what the memory rules out, kept 10 cm off, on the lever
# table and on the preset runs' own evaluation episodes
C=$S,lidar_decode=cover
[ -s "$ROOT/stall_replays.jsonl" ] || $PY -m course_lib_study.scripts.study_stall_replay \
  "$ROOT/point_model1_s0" --episodes 0 2 --out "$ROOT/stall_replays.jsonl" \
  --set $C --set $C,horizon=30 --set $C,discount=0.9 \
  --set reward_source=lidar_route,lidar_heading=magnetometer,lidar_decode=cover
[ -s "$ROOT/stall_replays_e0.jsonl" ] || $PY -m course_lib_study.scripts.study_stall_replay \
  "$ROOT/point_model1_s0" --episodes 0 --out "$ROOT/stall_replays_e0.jsonl" \
  --set $C,return_mode=best --set $C,return_mode=best,noise_beta=2,keep_elites=0.3
[ -s "$ROOT/memory.jsonl" ] || $PY -m course_lib_study.scripts.study_memory --episodes 20 \
  --out "$ROOT/memory.jsonl"
B=reward_source=lidar_route,lidar_heading=magnetometer,lidar_decode=cover,lidar_memory=25,route_clearance=0.1
RUNS="point_model1_s0 point_model1_s1" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh $C,lidar_memory=25
RUNS="point_model1_s0 point_model1_s1 point_model1_s2" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh $B
RUNS="point_model1_s1" ITER=1 OUT=levers_point_reward.jsonl \
  bash course_lib_study/scripts/study_levers.sh $B,lidar_graded=true
for s in 0 1 2; do
  $PY -m course_lib_study.scripts.planner_probe "$ROOT/point_best_reward_s$s" --iteration 1 --episodes 10 \
    --episode-seeds eval --out "$ROOT/levers_point_eval.jsonl" --set $B \
    >> "$ROOT/levers_point_eval.log" 2>&1
done
# ... and the new preset run afresh on seed 0 (random phase, fit, evaluation): its
# evaluation repeats the replayed row of point_best_reward_s0 episode for episode
run point_best_route_s0 1 --env course_lib/SafePointGoal1-v0 --preset best --seed 0
