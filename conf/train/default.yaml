iterations: 100    # L-BFGS iterations (the paper: 100 BFGS iterations)
