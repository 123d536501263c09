# @package _global_
# Sec. 4.2, third experiment: 10 cylinder demonstrations, tested on other rotations; K = 30 vs K = 0
# (paper: 0.09 +- 0.02 vs 0.19 +- 0.02; teacher 0.07 +- 0.01: python evaluate.py method=teacher scene=cylinder_test).
#   python train.py experiment=cylinder          # K = 30, seed 0: the model the experiment uses
#   python train.py -m experiment=cylinder       # K in {0, 30} x seeds 0, 1, 2
# The training set: cylinder_train, stratified rotations (session 15, chosen on the development set cylinder_dev).
# model.prune_threshold: 1.0 (session 16, chosen on cylinder_dev: benchmarks/cylinder_checks.sh).
# Chosen on training data only (issue 11, results/discussion/cylinder_obstacle.md): 3-fold
# leave-demonstrations-out on cylinder_train (data.holdout=3, eval.scenes=heldout); the pace (model.delta2)
# and the finger contact prior in session 8 (results/discussion/cylinder.md); the learned controller's own
# finger prior (model.contact_margin) in session 11 and the rollouts' horizon (control.steps) in session 12
# (results/discussion/cylinder_obstacle.md, "Session 11", "Session 12"). The noisy
# samples follow the training seed, so the +- over seeds includes sampling variance.
# The evaluation (beyond the paper, session 18): planner=starts (tric.runs.multistart), per scene the descent from
# home and 7 descents from home postures with the arm's joints perturbed (sigma 0.3 rad), each reached from home
# along a tracked line; the end with the lowest f o phi is kept. Chosen on cylinder_dev (benchmarks/cylinder_checks_5.sh:
# 139/140, mean 0.070, against 127/140, 0.119 with the paper's one descent). planner=none is the paper's controller:
#   python train.py -m experiment=cylinder planner=none   # the same fits (train.cache=true), one descent from home
defaults:
  - override /scene: cylinder_train
  - override /planner: starts
hydra:
  sweeper:
    params:
      model.K: 0,30
      seed: 0,1,2
data:
  N: 10
  seed: ${seed}
  demo_steps: 200           # the teacher's demonstrations stay 200 cycles (control.steps below is the rollouts')
model:
  prune_threshold: 1.0      # no correlation pruning (constant features still go): 214 features. Session 16, chosen on
                            # cylinder_dev (134/140 against 131/140 with 0.9999, which session 8 chose on the folds
                            # to keep the object-frame coordinates that see the cylinder's axis; 0.98 prunes them)
  delta2: 0.003             # Eq. (8) pace: f o phi falls about 0.3 over a 200-cycle demonstration; the paper's
                            # 0.03 per cycle asks for 20x that and descends past the demonstrated approach
  contact_margin: 0.025     # the learned controller's own finger prior, 1 mm earlier than the teacher's (below):
                            # f o phi's minimum lies ~1 cm inside, and its fingers meet a lying cylinder with a
                            # box edge, where the capsule reaches ~1 mm beyond the finger (session 11, the folds)
control:
  steps: 400                # every method's rollout horizon on the cylinders: 2x the demonstrations' 200 cycles, so
                            # the paced descent (delta2 0.003) reaches f o phi's floor (session 12, the folds)
  contact_margin: 0.024     # the teacher's finger prior (its demonstrations): it starts where the pads meet the
                            # surface (pad_allowance 0.03 m, the capsules reach 6-7 mm beyond the pads)
eval:
  scenes: cylinder_test
