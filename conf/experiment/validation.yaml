# @package _global_
# Sec. 4.2, first experiment: TRIC with the defaults (K = 30, M = 60, N = 27, L_g on) on the 15
# validation scenes, over 7 training seeds (paper: teacher 0.06 +- 0.01, TRIC 0.08 +- 0.01).
#   python train.py -m experiment=validation
hydra:
  sweeper:
    params:
      seed: 0,1,2,3,4,5,6
