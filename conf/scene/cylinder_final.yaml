# Final cylinder set (issue 11), drawn once with a new seed (103) after every choice was frozen:
# 10 rotations uniform in [0, pi/2] about Y at the training position, as `cylinder_test`.
name: cylinder_final
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}
count: 10
seed: 103
