# 10 evenly spaced rotations 0, 10, ..., 90 deg, both ends included, as the sphere grid spans its box
# (session 15's training-set design rows, results/discussion/cylinder_obstacle.md; not a default).
name: cylinder_train_grid
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
draw: grid
