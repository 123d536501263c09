#!/usr/bin/env bash
# Session 16's checks of experiment=cylinder's remaining defaults on the development set
# (results/discussion/cylinder_obstacle.md, "Session 16"): K = 30, seeds 0-6, trained on cylinder_train and
# scored on cylinder_dev (20 rotations, a seed no other set uses; no test set), one setting changed per row:
# the L1 weight loss.alpha_w (default 0.001), the noise data.sigma (default 0.05), 100 noisy samples per step
# instead of 60, the stratified rotations moved 10 cm off the robot's mirror plane (scored on the off-plane
# development set), no correlation pruning (model.prune_threshold 1.0; every other row runs with 0.9999, the default
# when they ran, which session 16 replaced by 1.0 after them) and the L_g weight loss.alpha_g (default 0.4). About 45 minutes on 2 cores. The summary table (one row per sweep, in this order:
# the defaults, alpha_w 0.0003, 0.003, sigma 0.035, 0.07, M = 100, off the plane, prune 1.0, alpha_g 0.8, 0.2) is printed at the end by
#   python benchmarks/cylinder_ranges.py OUT/defaults OUT/alpha_w_0.0003 ... (below)
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks.sh OUT}
mkdir -p "$OUT"
. "$(dirname "$0")/cylinder_sweep.sh"  # run NAME SCENES OVERRIDES...
run defaults cylinder_dev model.prune_threshold=0.9999
run alpha_w_0.0003 cylinder_dev model.prune_threshold=0.9999 loss.alpha_w=0.0003
run alpha_w_0.003 cylinder_dev model.prune_threshold=0.9999 loss.alpha_w=0.003
run sigma_0.035 cylinder_dev model.prune_threshold=0.9999 data.sigma=0.035
run sigma_0.07 cylinder_dev model.prune_threshold=0.9999 data.sigma=0.07
run M_100 cylinder_dev model.prune_threshold=0.9999 data.M_build=100 data.M=100
run offplane_stratified cylinder_dev_offplane model.prune_threshold=0.9999 scene=cylinder_train_offplane +scene.draw=stratified
run prune_1.0 cylinder_dev model.prune_threshold=1.0
run alpha_g_0.8 cylinder_dev model.prune_threshold=0.9999 loss.alpha_g=0.8
run alpha_g_0.2 cylinder_dev model.prune_threshold=0.9999 loss.alpha_g=0.2
python benchmarks/cylinder_ranges.py "$OUT"/defaults "$OUT"/alpha_w_0.0003 "$OUT"/alpha_w_0.003 "$OUT"/sigma_0.035 \
  "$OUT"/sigma_0.07 "$OUT"/M_100 "$OUT"/offplane_stratified "$OUT"/prune_1.0 "$OUT"/alpha_g_0.8 "$OUT"/alpha_g_0.2
