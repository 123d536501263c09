# @package _global_
# Paper Fig. 6: the effect of the number of demonstrations N (nested grid subsets), same 4 variants.
#   python train.py -m experiment=fig6_demos
hydra:
  sweeper:
    params:
      data.N: 3,9,27
      model.K: 0,30
      loss.alpha_g: 0.0,0.4
      seed: 0,1,2
eval:
  pictures: false
