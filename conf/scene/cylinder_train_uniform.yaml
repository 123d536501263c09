# cylinder_train as it was drawn until session 15: 10 angles uniform in [0, pi/2] (seed 101), which
# happen to span 20-88 deg only; kept for the training-set design rows (results/discussion/cylinder_obstacle.md).
name: cylinder_train_uniform
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 101
