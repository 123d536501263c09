iterations: 100    # L-BFGS iterations (the paper: 100 BFGS iterations)
offending_rounds: 0   # > 0: retrain with the learned controller's rollouts as extra samples (tric.offending)
offending_states: 10  # rollout states per scene added in each round
