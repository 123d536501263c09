#!/usr/bin/env bash
# Session 18's checks of experiment=cylinder on the development set (results/discussion/cylinder_obstacle.md,
# "Session 18"): K = 30, seeds 0-6, trained on cylinder_train and scored on cylinder_dev (20 rotations; no test set),
# with session 16's config and one round of Eq. (6)'s offending answers compared at the goal
# (train.offending_at=final_step: each training rollout's end, where the learned controller came to rest, is ranked
# above the demonstration's final posture, weighted by its joint distance from it, times train.offending_weight;
# tric.methods.tric.offending). Rows: the config, weights 3, 10 and 30, and weight 10 with two rounds.
# The rule, written down before the rows ran: a row replaces the config only with at least 3 more development
# successes (of 140) than the first row and a lower mean error; among rows that pass, the most successes, then the
# lower mean error. About 30 minutes on 2 cores. The summary table (one row per sweep, in this order) is printed at the
# end by benchmarks/cylinder_ranges.py.
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks_3.sh OUT}
mkdir -p "$OUT"
. "$(dirname "$0")/cylinder_sweep.sh"  # run NAME SCENES OVERRIDES...
G="train.offending_states=1 train.offending_at=final_step"
run config cylinder_dev
run goal_w3 cylinder_dev train.offending_rounds=1 $G train.offending_weight=3
run goal_w10 cylinder_dev train.offending_rounds=1 $G train.offending_weight=10
run goal_w30 cylinder_dev train.offending_rounds=1 $G train.offending_weight=30
run goal_w10_r2 cylinder_dev train.offending_rounds=2 $G train.offending_weight=10
python benchmarks/cylinder_ranges.py "$OUT"/config "$OUT"/goal_w3 "$OUT"/goal_w10 "$OUT"/goal_w30 "$OUT"/goal_w10_r2
