#!/usr/bin/env bash
# Session 18's checks of planner=starts (tric.runs.multistart, beyond the paper: per scene the descent from home and
# starts - 1 descents from home postures with the arm's joints perturbed, each reached from home along a tracked
# line; the end with the lowest f o phi is kept) on the development set (results/discussion/cylinder_obstacle.md,
# "Session 18"). K = 30, seeds 0-6, experiment=cylinder trained on cylinder_train and scored on cylinder_dev (20
# rotations; no test set); the fits are trained once (train.cache) and every row scores the same models.
# The rule, written down before the rows ran: a row replaces the configuration (the first row, no planner) only with
# at least 3 more development successes (of 140) and a lower mean error; among rows that pass, the most successes,
# then the lower mean error. About 20 minutes on 2 cores. The summary table is printed at the end by
# benchmarks/cylinder_ranges.py.
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks_5.sh OUT}
mkdir -p "$OUT"
. "$(dirname "$0")/cylinder_sweep.sh"  # run NAME SCENES OVERRIDES...
run config cylinder_dev
run starts_8 cylinder_dev planner=starts
run starts_8_sigma_0.3 cylinder_dev planner=starts planner.start_sigma=0.3
run starts_16 cylinder_dev planner=starts planner.starts=16
python benchmarks/cylinder_ranges.py "$OUT"/config "$OUT"/starts_8 "$OUT"/starts_8_sigma_0.3 "$OUT"/starts_16
