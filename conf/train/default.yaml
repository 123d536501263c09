iterations: 100    # L-BFGS iterations (the paper: 100 BFGS iterations)
restarts: 4        # initialisations trained (seeds seed*4 .. seed*4+3); the one whose controller ends closest to the demonstrations on the training scenes is kept (tric.runs.selection)
offending_rounds: 0   # > 0: retrain with the learned controller's rollouts as extra samples (tric.runs.offending)
offending_states: 10  # rollout states per scene added in each round (1: where each rollout ends)
offending_at: every_step  # every_step: each step weighs them by Eq. (14); final_step: only the demonstration's last step, by the distance to its end (Eq. 6-7)
offending_weight: 1.0     # multiplies the added samples' weights
offending_keep: last      # last: the last round's fit; best: of rounds 0 (the paper's fit) .. R, the one whose controller ends closest to the demonstrations on the training scenes (the restarts' rule)
threads: 1            # torch threads of the optimiser's large products (TRIC's L-BFGS over the S x M samples); null: the cores this process may use in a single run, 1 in a -m sweep. More than 1 is faster but changes the fit's last bits, which L-BFGS amplifies into another model (experiment=clutter seed 0: final loss 1.99761 on 1 thread, 2.00996 on 2), so 1 is the default and the value is part of the fit cache key; rollouts keep the top-level `threads`
workers: null         # restarts trained at a time, each on one thread; null: one per core in a single run, 1 in a -m sweep (or with threads > 1). The fits are the same bit for bit, so it is not part of the fit cache key
cache: false          # true: reuse an identical earlier fit from data.cache_dir (tric.runs.fitting.fit_cache_path); benchmarks/reproduce.sh turns it on
