# cylinder_train_uniform (the draw before session 15) moved 10 cm off the robot's mirror plane y = 0, where the teacher's side of approach
# is decided by rounding (session 15, results/discussion/cylinder_obstacle.md; not a default).
name: cylinder_train_offplane
kind: cylinder
position: [0.55, 0.10, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 101
