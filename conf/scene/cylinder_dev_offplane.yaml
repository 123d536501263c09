# cylinder_dev moved 10 cm off the mirror plane y = 0, as cylinder_train_offplane (session 15; not a default).
name: cylinder_dev_offplane
kind: cylinder
position: [0.55, 0.10, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 20
seed: 106
