#!/usr/bin/env bash
# Session 17's checks of experiment=cylinder on the development set (results/discussion/cylinder_obstacle.md,
# "Session 17"): K = 30, seeds 0-6, trained on cylinder_train and scored on cylinder_dev (20 rotations; no test set),
# with session 16's config (model.prune_threshold 1.0) and one setting changed per row: 8 restarts instead of 4, the
# 14 joint angles appended to the features (features.joints, the lab's GetFeatures), the lab's noisy samples
# (sigma 0.07, 30 % single-joint samples, 30 % fingers-only samples in the last 5 recorded steps), and the last two
# of those alone. The rule, written down before the rows ran: a row replaces the config only with at least 3 more
# development successes (of 140) than the first row and a lower mean error. About 25 minutes on 2 cores. The summary
# table (one row per sweep, in this order) is printed at the end by benchmarks/cylinder_ranges.py.
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks_2.sh OUT}
mkdir -p "$OUT"
. "$(dirname "$0")/cylinder_sweep.sh"  # run NAME SCENES OVERRIDES...
run config cylinder_dev
run restarts_8 cylinder_dev train.restarts=8
run joints cylinder_dev features.joints=true
run lab_noise cylinder_dev data.sigma=0.07 data.single_joint=0.3 data.fingers_only=0.3 data.fingers_steps=5
run single_joint_0.3 cylinder_dev data.single_joint=0.3
run fingers_only_0.3 cylinder_dev data.fingers_only=0.3 data.fingers_steps=5
python benchmarks/cylinder_ranges.py "$OUT"/config "$OUT"/restarts_8 "$OUT"/joints "$OUT"/lab_noise \
  "$OUT"/single_joint_0.3 "$OUT"/fingers_only_0.3
