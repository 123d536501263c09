# @package _global_
# Issue 16 (beyond the paper): the learned cost in a global planner, grasping in clutter.
#   python train.py experiment=clutter          # K = 30, seed 0: trains as experiment=obstacle, evaluates with planner=ompl on clutter
#   python train.py -m experiment=clutter       # seeds 0, 1, 2
#   python evaluate.py checkpoint=RUN_DIR planner=ompl scene=clutter   # the same evaluation of any run
# The model is experiment=obstacle's (prune 0.9999, noisy samples tied to the seed; with train.cache=true the
# same fits): chosen for the planner on clutter_dev (the grid's training targets in clutter of their own),
# seeds 0 and 1, against the defaults (0.98), as were the planner's settings (conf/planner/ompl.yaml); the clutter
# test set had been scored before the last choice (the algorithm): results/discussion/clutter.md says in which order.
defaults:
  - obstacle                # experiment=obstacle's model, data and finger prior (control.contact_margin: 0.024, also
                            # chosen on clutter_dev, seeds 0 and 1: 10 and 10 of 10 against 9 and 8, session 8) and
                            # pace (model.delta2: 0.01; on clutter_dev 10 and 10 of 10, mean 0.069 and 0.075, against
                            # 10 and 10, 0.073 and 0.075 with 0.03, session 9)
  - override /planner: ompl
eval:
  scenes: clutter
