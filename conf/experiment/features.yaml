# @package _global_
# Sec. 4.3 (Figs. 9, 10): the feature scores of the default model; each run writes
# feature_scores.png and feature_pair_maps.png and logs them to TensorBoard.
#   python train.py -m experiment=features
hydra:
  sweeper:
    params:
      seed: 0,1,2
