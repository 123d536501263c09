#!/usr/bin/env bash
# The whole reproduction (paper Sec. 4): every experiment sweep (3 seeds) with the joblib launcher,
# the teacher on the test sets, then RESULTS.md (python -m tric.reports.report). Usage: bash benchmarks/reproduce.sh [OUT]
# Data sets and fits are cached in OUT/cache, empty at the start: every data set is built and
# every distinct fit trained once during the run (train.cache=true: sweeps that score the same
# model on other scenes, e.g. Fig. 7 and the obstacle, reuse the fit; tric.runs.fitting.fit_cache_path).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-multirun/reproduce}
rm -rf "$OUT/cache"
mkdir -p "$OUT"
start=$(date +%s)
for e in validation fig5_samples fig6_demos fig7_dpl cylinder obstacle features tric_wide_noise obstacle_wide_noise obstacle_starts; do
  python train.py -m experiment=$e hydra.sweep.dir="$OUT/$e" train.cache=true data.cache_dir="$OUT/cache" \
    > "$OUT/$e.log" 2>&1 || echo "sweep $e: some jobs failed (see $OUT/$e.log)"
done
# the paper's controller (one descent from home) on the cylinder fits, which experiment=cylinder evaluates with planner=starts
python train.py -m experiment=cylinder planner=none hydra.sweep.dir="$OUT/cylinder_paper" train.cache=true \
  data.cache_dir="$OUT/cache" > "$OUT/cylinder_paper.log" 2>&1 || echo "sweep cylinder_paper: some jobs failed"
# issue 11: the cylinder models on cylinders moved 5-10 cm, the obstacle models on the second layout
# (the same fits: train.cache=true), then the final sets drawn once (scored after every choice was frozen)
python train.py -m experiment=cylinder eval.scenes=cylinder_shifted hydra.sweep.dir="$OUT/cylinder_shifted" train.cache=true \
  data.cache_dir="$OUT/cache" > "$OUT/cylinder_shifted.log" 2>&1 || echo "sweep cylinder_shifted: some jobs failed"
for e in obstacle:obstacle_large obstacle_starts:obstacle_large validation:validation_final cylinder:cylinder_final \
    cylinder:cylinder_final_2 cylinder:cylinder_final_3 cylinder:cylinder_final_4 cylinder:cylinder_final_5 obstacle:obstacle_final obstacle_starts:obstacle_final clutter:clutter_final; do
  x=${e%%:*} d=${e##*:}
  if [ "$x" = obstacle_starts ]; then d=${x}_$d; fi   # the extension's sweeps get folders of their own
  python train.py -m experiment=$x eval.scenes=${e##*:} hydra.sweep.dir="$OUT/$d" train.cache=true \
    data.cache_dir="$OUT/cache" > "$OUT/$d.log" 2>&1 || echo "sweep $d: some jobs failed"
done
# the Franka Panda (second robot): experiment=panda on panda_validation, then the final set drawn once (the same fits)
python train.py -m experiment=panda hydra.sweep.dir="$OUT/panda" train.cache=true data.cache_dir="$OUT/cache" \
  > "$OUT/panda.log" 2>&1 || echo "sweep panda: some jobs failed (see $OUT/panda.log)"
python train.py -m experiment=panda eval.scenes=panda_final hydra.sweep.dir="$OUT/panda_final" train.cache=true \
  data.cache_dir="$OUT/cache" > "$OUT/panda_final.log" 2>&1 || echo "sweep panda_final: some jobs failed"
for s in panda_validation panda_final; do
  python evaluate.py robot=panda method=teacher scene=$s hydra.run.dir="$OUT/teacher_$s" > "$OUT/teacher_$s.log" 2>&1
done
# issue 16: the obstacle models (the same fits) through the global planner in clutter, and the teacher with the planner
python train.py -m experiment=clutter hydra.sweep.dir="$OUT/clutter" train.cache=true data.cache_dir="$OUT/cache" \
  > "$OUT/clutter.log" 2>&1 || echo "sweep clutter: some jobs failed (see $OUT/clutter.log)"
for s in clutter clutter_final; do
  python evaluate.py method=teacher planner=ompl scene=$s hydra.run.dir="$OUT/teacher_$s" > "$OUT/teacher_$s.log" 2>&1
done
for s in validation grid cylinder_test obstacle cylinder_shifted obstacle_large validation_final cylinder_final cylinder_final_2 cylinder_final_3 cylinder_final_4 cylinder_final_5 obstacle_final; do
  python evaluate.py method=teacher scene=$s hydra.run.dir="$OUT/teacher_$s" > "$OUT/teacher_$s.log" 2>&1
done
# RESULTS.md (with results/discussion/*.md merged), results/report.md, report.csv and the figures
python -m tric.reports.report "$OUT"/validation "$OUT"/fig5_samples "$OUT"/fig6_demos "$OUT"/fig7_dpl "$OUT"/cylinder "$OUT"/cylinder_paper "$OUT"/obstacle \
  "$OUT"/features "$OUT"/tric_wide_noise "$OUT"/obstacle_wide_noise "$OUT"/cylinder_shifted "$OUT"/obstacle_large \
  "$OUT"/validation_final "$OUT"/cylinder_final "$OUT"/cylinder_final_2 "$OUT"/cylinder_final_3 "$OUT"/cylinder_final_4 "$OUT"/cylinder_final_5 "$OUT"/obstacle_final "$OUT"/panda "$OUT"/panda_final "$OUT"/clutter \
  "$OUT"/clutter_final "$OUT"/obstacle_starts "$OUT"/obstacle_starts_obstacle_large "$OUT"/obstacle_starts_obstacle_final \
  "$OUT"/teacher_*/ --out results --results RESULTS.md > /dev/null
echo "reproduction: $(( $(date +%s) - start )) s wall; RESULTS.md and results/report.csv from $OUT"
