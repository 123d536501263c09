iterations: 100    # L-BFGS iterations (the paper: 100 BFGS iterations)
restarts: 4        # initialisations trained (seeds seed*4 .. seed*4+3); the one whose controller ends closest to the demonstrations on the training scenes is kept (tric.runs.selection)
offending_rounds: 0   # > 0: retrain with the learned controller's rollouts as extra samples (tric.runs.offending)
offending_states: 10  # rollout states per scene added in each round
threads: null         # torch threads of the optimiser's large products (TRIC's L-BFGS over the S x M samples); null: the cores this process may use in a single run, 1 in a -m sweep (its jobs share the cores); the fit is the same bit for bit (tests/test_training_threads.py); rollouts keep the top-level `threads`
cache: false          # true: reuse an identical earlier fit from data.cache_dir (tric.runs.fitting.fit_cache_path); benchmarks/reproduce.sh turns it on
