# @package _global_
# Sec. 4.2, third experiment: 10 cylinder demonstrations, tested on other rotations; K = 30 vs K = 0
# (paper: 0.09 +- 0.02 vs 0.19 +- 0.02; teacher 0.07 +- 0.01: python evaluate.py method=teacher scene=cylinder_test).
#   python train.py experiment=cylinder          # K = 30, seed 0: the model the experiment uses
#   python train.py -m experiment=cylinder       # K in {0, 30} x seeds 0, 1, 2
# Chosen on training data only (issue 11, results/discussion/cylinder_obstacle.md): 3-fold
# leave-demonstrations-out on cylinder_train (data.holdout=3, eval.scenes=heldout). The noisy
# samples follow the training seed, so the +- over seeds includes sampling variance.
defaults:
  - override /scene: cylinder_train
hydra:
  sweeper:
    params:
      model.K: 0,30
      seed: 0,1,2
data:
  N: 10
  seed: ${seed}
model:
  prune_threshold: 0.9999   # keep the object-frame coordinates that see the cylinder's axis (0.98 prunes them)
eval:
  scenes: cylinder_test
