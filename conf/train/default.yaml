iterations: 100    # L-BFGS iterations (the paper: 100 BFGS iterations)
restarts: 4        # initialisations trained (seeds seed*4 .. seed*4+3); the one whose controller ends closest to the demonstrations on the training scenes is kept (tric.runs.selection)
offending_rounds: 0   # > 0: retrain with the learned controller's rollouts as extra samples (tric.runs.offending)
offending_states: 10  # rollout states per scene added in each round
cache: false          # true: reuse an identical earlier fit from data.cache_dir (tric.runs.fitting.fit_cache_path); benchmarks/reproduce.sh turns it on
