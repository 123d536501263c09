# Cylinder development scenes (session 15): drawn once to compare training-set designs without scoring a
# test set; cylinder_test's recipe (angles uniform in [0, pi/2]) with its own seed and 20 scenes.
name: cylinder_dev
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 20
seed: 106
