# Demonstrations and noisy samples (paper Sec. 3.3, 4): tric.data.DataConfig
M: 60              # noisy samples per time step used for training (a subset of M_build)
M_build: 60        # noisy samples drawn and cached
N: 27              # demonstrations: 3, 9 or 27 (nested subsets of the grid, tric.scenes.grid_subset)
sigma: 0.05        # rad, Eq. (12)
single_joint: 0.0  # fraction of samples perturbing one joint only (the lab's script); 0 is Eq. (12)
seed: 0            # data seed (noisy samples); scenes have their own seeds
max_rounds: 200
cache_dir: .cache/tric
demonstrations: null   # an .npz of your own demonstrations (tric.data.load_demonstrations)
