# Cylinder final set 5 (session 18): drawn after experiment=cylinder's planner=starts was chosen on cylinder_dev,
# scored once by benchmarks/reproduce.sh; cylinder_test's recipe with a seed no other set uses.
name: cylinder_final_5
kind: cylinder
position: [0.55, 0.0, 0.30]
radius: 0.05
length: 0.30
angle: {low: 0.0, high: 1.5707963267948966}   # [0, pi/2]
count: 10
seed: 109
