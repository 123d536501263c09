# Demonstrations and noisy samples (paper Sec. 3.3, 4): tric.runs.dataset.DataConfig
M: 60              # noisy samples per time step used for training (a subset of M_build)
M_build: 60        # noisy samples drawn and cached
N: 27              # demonstrations: 3, 9 or 27 (nested subsets of the grid, tric.core.scenes.grid_subset)
sigma: 0.05        # rad, Eq. (12)
single_joint: 0.0  # fraction of samples perturbing one joint only (the lab's script); 0 is Eq. (12)
fingers_only: 0.0  # fraction of the last fingers_steps steps' samples that perturb the hand's joints only (the lab's script)
fingers_steps: 0   # recorded steps at the end of each demonstration with fingers-only samples (0: off)
starts: 0          # extra teacher demonstrations per scene, each from the home posture with the arm's joints perturbed (EXTENSION beyond the paper, whose demonstrations all start at home); teacher failures are dropped
start_sigma: 0.3   # rad: standard deviation of those arm perturbations (redrawn until within limits and collision-free)
holdout: 0         # >= 2: leave every holdout-th demonstration out of training (eval.scenes=heldout scores them)
holdout_fold: 0    # which of the holdout residues is left out
seed: 0            # data seed (noisy samples); data.seed=${seed} ties it to the training seed (the cylinder and obstacle experiments do); scenes have their own seeds
demo_steps: null   # control cycles of the teacher's demonstrations; null: control.steps (a longer evaluation horizon keeps the 5 s demonstrations)
max_rounds: 200
cache_dir: .cache/tric
demonstrations: null   # an .npz of your own demonstrations (tric.runs.dataset.load_demonstrations)
