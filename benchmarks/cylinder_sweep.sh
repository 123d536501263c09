# Sourced by benchmarks/cylinder_checks.sh and cylinder_checks_2.sh ... _5.sh (needs OUT): the one sweep each of their rows runs.
C="train.cache=true data.cache_dir=$OUT/cache"
run() {  # run NAME SCENES OVERRIDES...: experiment=cylinder, K = 30, seeds 0-6, scored on SCENES, into OUT/NAME
  local name=$1 scenes=$2; shift 2
  python train.py -m experiment=cylinder model.K=30 seed=0,1,2,3,4,5,6 eval.scenes=$scenes "$@" \
    hydra.sweep.dir="$OUT/$name" $C > "$OUT/$name.log" 2>&1 || echo "sweep $name: some jobs failed"
}
