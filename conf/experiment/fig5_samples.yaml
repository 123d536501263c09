# @package _global_
# Paper Fig. 5: the effect of the number of noisy samples M, for K in {0, 30} and L_g on/off.
#   python train.py -m experiment=fig5_samples
hydra:
  sweeper:
    params:
      data.M: 5,10,20,40,60
      model.K: 0,30
      loss.alpha_g: 0.0,0.4
      seed: 0,1,2
eval:
  pictures: false
