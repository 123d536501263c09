#!/usr/bin/env bash
# Session 18's second checks of experiment=cylinder on the development set (results/discussion/cylinder_obstacle.md,
# "Session 18"), after cylinder_checks_3.sh: the same offending answers at the goal, with the fit of each restart
# chosen among its rounds (train.offending_keep=best: round 0, the fit without them, included) by the restarts' own
# rule, the controller that ends closest to the demonstrations on the training scenes. K = 30, seeds 0-6,
# cylinder_train -> cylinder_dev. The rule, written down before the rows ran: a row replaces the config only with at
# least 3 more development successes (of 140) than the config row of cylinder_checks_3.sh (127/140, mean 0.119) and
# a lower mean error; among rows that pass, the most successes, then the lower mean error. About 25 minutes on 2 cores.
# As run in session 18 (after 9b95940), experiment=cylinder evaluates with planner=starts, so these rows are scored
# with it: compare them with cylinder_checks_5.sh's adopted row (139/140, 0.070), which none reaches.
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks_4.sh OUT}
mkdir -p "$OUT"
. "$(dirname "$0")/cylinder_sweep.sh"  # run NAME SCENES OVERRIDES...
G="train.offending_states=1 train.offending_at=final_step train.offending_keep=best"
run best_w3 cylinder_dev train.offending_rounds=1 $G train.offending_weight=3
run best_w10 cylinder_dev train.offending_rounds=1 $G train.offending_weight=10
run best_w30 cylinder_dev train.offending_rounds=1 $G train.offending_weight=30
run best_w10_r2 cylinder_dev train.offending_rounds=2 $G train.offending_weight=10
python benchmarks/cylinder_ranges.py "$OUT"/best_w3 "$OUT"/best_w10 "$OUT"/best_w30 "$OUT"/best_w10_r2
