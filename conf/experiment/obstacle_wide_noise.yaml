# @package _global_
# Fig. 8b with the wider noisy samples of tric_wide_noise (sigma 0.1 rad, 30 % single-joint):
# trained without obstacles, evaluated with a box B in the approach. The same fits as
# tric_wide_noise (train.cache=true reuses them), scored on the obstacle scenes.
#   python train.py -m experiment=obstacle_wide_noise
hydra:
  sweeper:
    params:
      seed: 0,1,2
data:
  sigma: 0.1
  single_joint: 0.3
eval:
  scenes: obstacle
