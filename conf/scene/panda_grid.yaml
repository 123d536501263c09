# Training set of the Panda (robot=panda): a sphere of 3 cm radius (the gripper opens 8 cm) at the
# 3 x 3 x 3 grid over a box in front of the arm, below and ahead of its home posture's hand.
name: panda_grid
kind: grid
box:
  low: [0.35, -0.2, 0.15]
  high: [0.6, 0.2, 0.4]
radius: 0.03
