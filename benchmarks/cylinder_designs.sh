#!/usr/bin/env bash
# Session 15's cylinder training-set design rows (results/discussion/cylinder_obstacle.md, "Session 15"):
# experiment=cylinder (K = 30, seeds 0-6) trained on each design and scored on the development set
# cylinder_dev (20 rotations, a seed no other set uses; no test set), the off-plane pair, and the grid's
# models on their own training scenes. About 20 minutes on 2 cores. Then:
#   python benchmarks/cylinder_ranges.py OUT/cylinder_train_uniform OUT/cylinder_train OUT/cylinder_train_grid \
#     OUT/cylinder_train_offplane OUT/grid_on_train
set -u
OUT=${1:?usage: bash benchmarks/cylinder_designs.sh OUT}
mkdir -p "$OUT"
C="train.cache=true data.cache_dir=$OUT/cache"
for s in cylinder_dev cylinder_dev_offplane; do
  python evaluate.py method=teacher scene=$s hydra.run.dir="$OUT/teacher_$s" > "$OUT/teacher_$s.log" 2>&1
done
for tr in cylinder_train_uniform cylinder_train cylinder_train_grid; do
  python train.py -m experiment=cylinder model.K=30 seed=0,1,2,3,4,5,6 scene=$tr eval.scenes=cylinder_dev \
    hydra.sweep.dir="$OUT/$tr" $C > "$OUT/$tr.log" 2>&1 || echo "sweep $tr: some jobs failed"
done
python train.py -m experiment=cylinder model.K=30 seed=0,1,2,3,4,5,6 scene=cylinder_train_offplane \
  eval.scenes=cylinder_dev_offplane hydra.sweep.dir="$OUT/cylinder_train_offplane" $C > "$OUT/offplane.log" 2>&1 \
  || echo "sweep offplane: some jobs failed"
python train.py -m experiment=cylinder model.K=30 seed=0,1,2,3,4,5,6 scene=cylinder_train_grid \
  eval.scenes=cylinder_train_grid hydra.sweep.dir="$OUT/grid_on_train" $C > "$OUT/grid_on_train.log" 2>&1 \
  || echo "sweep grid_on_train: some jobs failed"
