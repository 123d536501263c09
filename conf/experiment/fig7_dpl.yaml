# @package _global_
# Paper Fig. 7: TRIC against DPL as the test scenes move away from the training scenes
# ((a) perturbed_0 = 30 training scenes, (b) 2 cm, (c) 4 cm); tric_linear is TRIC with K = 0.
#   python train.py -m experiment=fig7_dpl        (or python -m tric.reports.compare, which trains once per seed)
hydra:
  sweeper:
    params:
      model: tric,tric_linear,dpl_mse,dpl_howard
      eval.scenes: perturbed_0,perturbed_2,perturbed_4
      seed: 0,1,2
eval:
  pictures: false
