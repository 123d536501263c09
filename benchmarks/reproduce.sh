#!/usr/bin/env bash
# The whole reproduction (paper Sec. 4): every experiment sweep (3 seeds) with the joblib launcher,
# the teacher on the test sets, then RESULTS.md (python -m tric.reports.report). Usage: bash benchmarks/reproduce.sh [OUT]
# Data sets and fits are cached in OUT/cache, empty at the start: every data set is built and
# every distinct fit trained once during the run (train.cache=true: sweeps that score the same
# model on other scenes, e.g. Fig. 7 and the obstacle, reuse the fit; tric.runs.fitting.fit_cache_path).
#
# Scheduling: the sweeps and the teacher's evaluations are tasks of a pool that keeps JOBS of them
# running (default: one per core, `nproc`), each sweep one job at a time (hydra.launcher.n_jobs=1)
# on one torch thread, as every job ran before. So a core never waits for the end of a sweep, a
# sweep's last odd job or a teacher's evaluation, and every job computes what it computed when the
# sweeps ran one after another with two jobs at a time (the jobs do not depend on their order: a
# fit or data set asked for by two tasks at once is built once, under its lock, tric.runs.cache).
# Phase 1 trains (the longest sweeps first); phase 2, after it, scores the cached fits on other
# scene sets. JOBS=1 runs the tasks one after another.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-multirun/reproduce}
JOBS=${JOBS:-$(nproc)}
rm -rf "$OUT/cache"
mkdir -p "$OUT"
start=$(date +%s)
failed="$OUT/failed.txt"
: > "$failed"

sweep() {  # sweep NAME OVERRIDES...: one `train.py -m` sweep into OUT/NAME, its log OUT/NAME.log
  local name=$1; shift
  python train.py -m "$@" hydra.sweep.dir="$OUT/$name" hydra.launcher.n_jobs=1 train.cache=true \
    data.cache_dir="$OUT/cache" > "$OUT/$name.log" 2>&1 || echo "sweep $name: some jobs failed (see $OUT/$name.log)" >> "$failed"
}

evaluate() {  # evaluate NAME OVERRIDES...: one `evaluate.py` run (the teacher) into OUT/NAME
  local name=$1; shift
  python evaluate.py "$@" hydra.run.dir="$OUT/$name" > "$OUT/$name.log" 2>&1 \
    || echo "$name: failed (see $OUT/$name.log)" >> "$failed"
}

pool() {  # pool TASK...: each TASK a command line (a function and its arguments), JOBS at a time
  local task
  for task in "$@"; do
    while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n || true; done
    eval "$task" &
  done
  wait
}

# phase 1: the sweeps that train, longest first (their job seconds in session 18's run), then the teacher's runs
phase1=(
  "sweep fig5_samples experiment=fig5_samples"
  "sweep obstacle_starts experiment=obstacle_starts"
  "sweep fig6_demos experiment=fig6_demos"
  "sweep validation experiment=validation"
  "sweep fig7_dpl experiment=fig7_dpl"
  "sweep cylinder experiment=cylinder"
  "sweep obstacle experiment=obstacle"
  "sweep tric_wide_noise experiment=tric_wide_noise"
  "sweep panda experiment=panda"             # the Franka Panda (second robot) on panda_validation
  "sweep clutter experiment=clutter"         # issue 16: the obstacle models (the same fits) in clutter, through the global planner
  "sweep obstacle_wide_noise experiment=obstacle_wide_noise"
  "sweep features experiment=features"
  "evaluate teacher_clutter method=teacher planner=ompl scene=clutter"
  "evaluate teacher_clutter_final method=teacher planner=ompl scene=clutter_final"
  "evaluate teacher_panda_validation robot=panda method=teacher scene=panda_validation"
  "evaluate teacher_panda_final robot=panda method=teacher scene=panda_final"
)
for s in validation grid cylinder_test obstacle cylinder_shifted obstacle_large validation_final cylinder_final \
    cylinder_final_2 cylinder_final_3 cylinder_final_4 cylinder_final_5 obstacle_final; do
  phase1+=("evaluate teacher_$s method=teacher scene=$s")
done
pool "${phase1[@]}"

# phase 2: the cached fits on other scenes. The paper's controller (one descent from home) on the cylinder fits, which
# experiment=cylinder evaluates with planner=starts; issue 11: the cylinder models on cylinders moved 5-10 cm, the
# obstacle models on the second layout, then the final sets drawn once (scored after every choice was frozen)
phase2=(
  "sweep cylinder_paper experiment=cylinder planner=none"
  "sweep cylinder_shifted experiment=cylinder eval.scenes=cylinder_shifted"
  "sweep panda_final experiment=panda eval.scenes=panda_final"
)
for e in obstacle:obstacle_large obstacle_starts:obstacle_large validation:validation_final cylinder:cylinder_final \
    cylinder:cylinder_final_2 cylinder:cylinder_final_3 cylinder:cylinder_final_4 cylinder:cylinder_final_5 \
    obstacle:obstacle_final obstacle_starts:obstacle_final clutter:clutter_final; do
  x=${e%%:*} d=${e##*:}
  if [ "$x" = obstacle_starts ]; then d=${x}_$d; fi   # the extension's sweeps get folders of their own
  phase2+=("sweep $d experiment=$x eval.scenes=${e##*:}")
done
pool "${phase2[@]}"
cat "$failed"

# RESULTS.md (with results/discussion/*.md merged), results/report.md, report.csv and the figures
python -m tric.reports.report "$OUT"/validation "$OUT"/fig5_samples "$OUT"/fig6_demos "$OUT"/fig7_dpl "$OUT"/cylinder "$OUT"/cylinder_paper "$OUT"/obstacle \
  "$OUT"/features "$OUT"/tric_wide_noise "$OUT"/obstacle_wide_noise "$OUT"/cylinder_shifted "$OUT"/obstacle_large \
  "$OUT"/validation_final "$OUT"/cylinder_final "$OUT"/cylinder_final_2 "$OUT"/cylinder_final_3 "$OUT"/cylinder_final_4 "$OUT"/cylinder_final_5 "$OUT"/obstacle_final "$OUT"/panda "$OUT"/panda_final "$OUT"/clutter \
  "$OUT"/clutter_final "$OUT"/obstacle_starts "$OUT"/obstacle_starts_obstacle_large "$OUT"/obstacle_starts_obstacle_final \
  "$OUT"/teacher_*/ --out results --results RESULTS.md > /dev/null
echo "reproduction: $(( $(date +%s) - start )) s wall ($JOBS tasks at a time); RESULTS.md and results/report.csv from $OUT"
