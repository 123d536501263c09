#!/usr/bin/env bash
# Session 16's checks of experiment=cylinder's remaining defaults on the development set
# (results/discussion/cylinder_obstacle.md, "Session 16"): K = 30, seeds 0-6, trained on cylinder_train and
# scored on cylinder_dev (20 rotations, a seed no other set uses; no test set), one setting changed per row:
# the L1 weight loss.alpha_w (default 0.001), the noise data.sigma (default 0.05), 100 noisy samples per step
# instead of 60, and the stratified rotations moved 10 cm off the robot's mirror plane (scored on the off-plane
# development set). About 35 minutes on 2 cores. The summary table (one row per sweep, in this order:
# the defaults, alpha_w 0.0003, 0.003, sigma 0.035, 0.07, M = 100, off the plane) is printed at the end by
#   python benchmarks/cylinder_ranges.py OUT/defaults OUT/alpha_w_0.0003 ... (below)
set -u
OUT=${1:?usage: bash benchmarks/cylinder_checks.sh OUT}
mkdir -p "$OUT"
C="train.cache=true data.cache_dir=$OUT/cache"
run() {  # run NAME SCENES OVERRIDES...: one 7-seed sweep scored on SCENES
  local name=$1 scenes=$2; shift 2
  python train.py -m experiment=cylinder model.K=30 seed=0,1,2,3,4,5,6 eval.scenes=$scenes "$@" \
    hydra.sweep.dir="$OUT/$name" $C > "$OUT/$name.log" 2>&1 || echo "sweep $name: some jobs failed"
}
run defaults cylinder_dev
run alpha_w_0.0003 cylinder_dev loss.alpha_w=0.0003
run alpha_w_0.003 cylinder_dev loss.alpha_w=0.003
run sigma_0.035 cylinder_dev data.sigma=0.035
run sigma_0.07 cylinder_dev data.sigma=0.07
run M_100 cylinder_dev data.M_build=100 data.M=100
run offplane_stratified cylinder_dev_offplane scene=cylinder_train_offplane +scene.draw=stratified
python benchmarks/cylinder_ranges.py "$OUT"/defaults "$OUT"/alpha_w_0.0003 "$OUT"/alpha_w_0.003 "$OUT"/sigma_0.035 \
  "$OUT"/sigma_0.07 "$OUT"/M_100 "$OUT"/offplane_stratified
