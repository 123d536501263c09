# Cylinder test (issue 11): cylinder_test's rotations drawn anew (seed 104) and each cylinder moved
# horizontally 5-10 cm (uniform distance, uniform direction) from the training position. A test set.
name: cylinder_shifted
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}
offset: {low: 0.05, high: 0.10}
count: 10
seed: 104
