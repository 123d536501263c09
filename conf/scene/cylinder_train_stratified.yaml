# cylinder_train's draw (seed 101) put into strata: angle k uniform in the k-th tenth of [0, pi/2]
# (session 15's training-set design rows, results/discussion/cylinder_obstacle.md; not a default).
name: cylinder_train_stratified
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 101
draw: stratified
