# Second final cylinder set (session 8), drawn once with a new seed (105) after the cylinder
# experiment's pace, horizon and contact prior were chosen on cylinder_train: `cylinder_final` had
# been scored with the earlier settings, so it is no longer a set scored once. 10 rotations uniform
# in [0, pi/2] about Y at the training position, as `cylinder_test`.
name: cylinder_final_2
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}
count: 10
seed: 105
