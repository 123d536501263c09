# @package _global_
# TRIC with wider noisy samples, as the lab's script drew them: sigma 0.1 rad instead of the
# paper's 0.05, and 30 % of the samples perturb one joint only. An ablation of the sampling;
# RESULTS.md compares it with the defaults.
#   python train.py -m experiment=tric_wide_noise
hydra:
  sweeper:
    params:
      seed: 0,1,2
data:
  sigma: 0.1
  single_joint: 0.3
