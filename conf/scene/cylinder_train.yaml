# Cylinder demonstrations (Sec. 4.2, Fig. 8a): 30 cm long, 5 cm radius, rotated about its Y axis
# by 10 angles in [0, pi/2] (0: upright, pi/2: lying along x), one uniform in each tenth of the range
# (draw: stratified; seed 101's uniform draws, which unstratified spanned only 20-88 deg:
# cylinder_train_uniform). Chosen in session 15 on cylinder_dev, a development set no test scores
# (results/discussion/cylinder_obstacle.md, "Session 15"). Lowest point >= 0.142 m.
name: cylinder_train
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 101
draw: stratified
