# Franka Emika Panda, 7-DoF arm + parallel gripper (urdf/panda.urdf, made by urdf/make_panda.py from
# example-robot-data, Apache-2.0: urdf/panda_LICENSE). The robot description (tric.core.description).
# python train.py robot=panda: the Panda's own training and validation sets (defaults below; the robot group comes
# after the groups it overrides in conf/config.yaml and conf/evaluate.yaml; scene=... on the command line still wins).
defaults:
  - override /scene@_global_.scene: panda_grid
  - override /eval@_global_.eval: panda
name: panda
urdf: panda.urdf
dof: 8                     # 7 arm joints + panda_finger_joint1 (panda_finger_joint2 mimics it)
landmarks:                 # tip/digit z axes: the pad normals, into the grasped object
  tips: [panda_left_tip, panda_right_tip]
  digits: [panda_left_digit, panda_right_digit]
  palm: panda_palm_center  # z: approach, x: closing direction (across the fingers)
hand:
  links: [panda_leftfinger, panda_rightfinger]   # may touch the target
  joints: [panda_finger_joint1]
# start posture: Franka's "ready" posture (the hand 0.59 m up above x = 0.31 m, pointing down), gripper open (0.04 m)
home: [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483, 0.04]
collision:
  table_exempt: [panda_link0, panda_link1]   # the base and the shoulder column stand on the table
  self_exclusions: []
  pad_allowance: 0.006      # m: the finger capsules reach 3.7 mm beyond the pads: a pad may indent the object 2.3 mm
  splits: {panda_hand: 3}   # body and rail each as 3 slabs: one capsule would inflate the rail top by 12 mm
teacher:
  pre_shapes: {}
  pre_shape_precision: {}
sample_scale: {panda_finger_joint1: 0.1}   # the noisy samples' sigma (0.05 rad) as 5 mm for the finger (metres)
# a rigid parallel gripper's landmarks leave few independent pair features (10-13 of 120 survive pruning at 0.98).
# Chosen on training data only (results/discussion/panda.md): leave-a-third-out folds of panda_grid (seed 0,
# python train.py robot=panda data.holdout=3 data.holdout_fold=F eval.scenes=heldout features.joints=J
# model.prune_threshold=P): joints off 0/18 (P = 0.98, 0.99); on: 10/18 (0.98), 15/18 (0.99), 27/27 (0.999,
# held-out error 0.008; 0.9999: 27/27, 0.015). Not scored while choosing: panda_validation, panda_final.
training:
  features.joints: true
  model.prune_threshold: 0.999
