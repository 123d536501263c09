# @package _global_
# Sec. 4.2, fourth experiment (Fig. 8b): trained without obstacles, evaluated with a box B in the approach.
#   python train.py experiment=obstacle          # K = 30, seed 0: the model the experiment uses
#   python train.py -m experiment=obstacle       # seeds 0, 1, 2
#   python train.py -m experiment=obstacle eval.scenes=obstacle_large   # the second layout (same fits with train.cache=true)
# Settings chosen on training data only (issue 11): the grid training targets with a box
# (scene=grid_obstacle, grid_obstacle_large), see results/discussion/cylinder_obstacle.md.
# The noisy samples follow the training seed.
hydra:
  sweeper:
    params:
      seed: 0,1,2
data:
  seed: ${seed}
model:
  prune_threshold: 0.9999   # chosen on grid_obstacle (training targets + box): 16/27 against 2/27 with 0.98
  delta2: 0.01              # Eq. (8) pace (the paper: 0.03); chosen on grid_obstacle + grid_obstacle_large, seed 0:
                            # 47/54 against 45/54 with 0.03 and 42/54 with 0.003 (session 9)
control:
  contact_margin: 0.024     # the finger prior starts where the pads meet the surface (as experiment=cylinder);
                            # chosen on grid_obstacle + grid_obstacle_large, seed 0: 45/54 against 39/54 (session 8)
eval:
  scenes: obstacle
