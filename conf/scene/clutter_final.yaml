# Final clutter set for the planner (issue 16): drawn once by benchmarks/make_clutter_final.py
# (seed 3003) after every planner setting was frozen, scored once; do not redraw or edit.
name: clutter_final
kind: list
scenes:
  - name: clutter_final_0   # walls: right
    target:
      shape: sphere
      radius: 0.05
      position: [0.419, 0.155, 0.323]
    obstacles:
    - shape: box
      size: [0.232, 0.312, 0.02]
      position: [0.439, 0.155, 0.498]
      rpy: [0.0, 0.0, 0.052]
    - shape: box
      size: [0.232, 0.02, 0.49]
      position: [0.439, 0.0, 0.245]
  - name: clutter_final_1   # walls: back
    target:
      shape: sphere
      radius: 0.05
      position: [0.436, 0.049, 0.388]
    obstacles:
    - shape: box
      size: [0.241, 0.241, 0.02]
      position: [0.456, 0.049, 0.567]
      rpy: [0.0, 0.0, -0.157]
    - shape: box
      size: [0.02, 0.241, 0.56]
      position: [0.594, 0.049, 0.28]
    - shape: box
      size: [0.073, 0.073, 0.08]
      position: [0.68, -0.148, 0.04]
    - shape: box
      size: [0.079, 0.079, 0.11]
      position: [0.659, 0.122, 0.055]
  - name: clutter_final_2   # walls: right
    target:
      shape: sphere
      radius: 0.05
      position: [0.631, 0.005, 0.324]
    obstacles:
    - shape: box
      size: [0.228, 0.259, 0.02]
      position: [0.651, 0.005, 0.478]
      rpy: [0.0, 0.0, 0.298]
    - shape: box
      size: [0.228, 0.02, 0.47]
      position: [0.651, -0.132, 0.235]
    - shape: box
      size: [0.078, 0.078, 0.09]
      position: [0.43, -0.024, 0.045]
  - name: clutter_final_3   # walls: right
    target:
      shape: sphere
      radius: 0.05
      position: [0.632, 0.113, 0.422]
    obstacles:
    - shape: box
      size: [0.246, 0.245, 0.02]
      position: [0.652, 0.113, 0.59]
      rpy: [0.0, 0.0, -0.088]
    - shape: box
      size: [0.246, 0.02, 0.58]
      position: [0.652, -0.019, 0.29]
    - shape: box
      size: [0.077, 0.077, 0.11]
      position: [0.45, 0.147, 0.055]
    - shape: box
      size: [0.076, 0.076, 0.14]
      position: [0.468, -0.12, 0.07]
  - name: clutter_final_4   # walls: none
    target:
      shape: sphere
      radius: 0.05
      position: [0.471, -0.004, 0.214]
    obstacles:
    - shape: box
      size: [0.253, 0.278, 0.02]
      position: [0.491, -0.004, 0.356]
      rpy: [0.0, 0.0, 0.067]
    - shape: box
      size: [0.063, 0.063, 0.07]
      position: [0.367, 0.123, 0.035]
    - shape: box
      size: [0.067, 0.067, 0.13]
      position: [0.661, -0.087, 0.065]
  - name: clutter_final_5   # walls: none
    target:
      shape: sphere
      radius: 0.05
      position: [0.604, -0.12, 0.366]
    obstacles:
    - shape: box
      size: [0.289, 0.278, 0.02]
      position: [0.624, -0.12, 0.508]
      rpy: [0.0, 0.0, -0.02]
    - shape: box
      size: [0.066, 0.066, 0.12]
      position: [0.697, 0.101, 0.06]
    - shape: box
      size: [0.066, 0.066, 0.09]
      position: [0.692, 0.212, 0.045]
  - name: clutter_final_6   # walls: left
    target:
      shape: sphere
      radius: 0.05
      position: [0.46, 0.078, 0.318]
    obstacles:
    - shape: box
      size: [0.287, 0.324, 0.02]
      position: [0.48, 0.078, 0.464]
      rpy: [0.0, 0.0, -0.183]
    - shape: box
      size: [0.287, 0.02, 0.45]
      position: [0.48, 0.221, 0.225]
    - shape: box
      size: [0.061, 0.061, 0.07]
      position: [0.393, -0.152, 0.035]
    - shape: box
      size: [0.073, 0.073, 0.07]
      position: [0.74, -0.118, 0.035]
  - name: clutter_final_7   # walls: none
    target:
      shape: sphere
      radius: 0.05
      position: [0.462, 0.129, 0.412]
    obstacles:
    - shape: box
      size: [0.283, 0.329, 0.02]
      position: [0.482, 0.129, 0.591]
      rpy: [0.0, 0.0, 0.016]
  - name: clutter_final_8   # walls: none
    target:
      shape: sphere
      radius: 0.05
      position: [0.567, 0.164, 0.224]
    obstacles:
    - shape: box
      size: [0.236, 0.278, 0.02]
      position: [0.587, 0.164, 0.407]
      rpy: [0.0, 0.0, 0.273]
    - shape: box
      size: [0.065, 0.065, 0.12]
      position: [0.359, -0.083, 0.06]
  - name: clutter_final_9   # walls: left
    target:
      shape: sphere
      radius: 0.05
      position: [0.645, 0.19, 0.249]
    obstacles:
    - shape: box
      size: [0.272, 0.29, 0.02]
      position: [0.665, 0.19, 0.397]
      rpy: [0.0, 0.0, -0.282]
    - shape: box
      size: [0.272, 0.02, 0.39]
      position: [0.665, 0.344, 0.195]
    - shape: box
      size: [0.055, 0.055, 0.12]
      position: [0.373, 0.239, 0.06]
    - shape: box
      size: [0.053, 0.053, 0.11]
      position: [0.375, -0.003, 0.055]
