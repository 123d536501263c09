# Cylinder test scenes: other rotations than cylinder_train (same ranges, another seed),
# 10 angles uniform in [0, pi/2] about the Y axis (0: upright, pi/2: lying along x).
name: cylinder_test
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 102
