# @package _global_
# The Franka Panda (second robot, conf/robot/panda.yaml): TRIC trained on the Panda teacher's 27 demonstrations
# (panda_grid) and scored on panda_validation, over seeds 0, 1, 2; the description's `training:` defaults
# (features.joints, model.prune_threshold; chosen on leave-a-third-out folds of panda_grid, results/discussion/panda.md)
# fill in the keys the command line does not set.
#   python train.py -m experiment=panda                           # panda_validation
#   python train.py -m experiment=panda eval.scenes=panda_final   # the final set, drawn once (same fits with train.cache=true)
#   python evaluate.py robot=panda method=teacher scene=panda_validation   # (and scene=panda_final): the teacher
defaults:
  - override /robot: panda
hydra:
  sweeper:
    params:
      seed: 0,1,2
