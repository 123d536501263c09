# Development set for the planner (issue 16), built from TRAINING targets only: 10 of the 27 grid
# training spheres, each with clutter of its own (lids 12-19 cm above the centre, side walls, shelf
# boards, table boxes) in layouts that differ from the `clutter` test set's. Used to choose the
# planner's TRIC model and settings (results/discussion/clutter.md); no test target in it.
name: clutter_dev
kind: list
scenes:
  - name: clutter_dev_0   # a lid 14 cm above, a box on the table beside the approach
    target: {shape: sphere, radius: 0.05, position: [0.55, 0.0, 0.35]}
    obstacles:
      - {shape: box, size: [0.28, 0.3, 0.02], position: [0.57, 0.0, 0.49]}
      - {shape: box, size: [0.07, 0.07, 0.1], position: [0.4, 0.2, 0.05]}
  - name: clutter_dev_1   # a low target, a lid 15 cm above and a wall on the right
    target: {shape: sphere, radius: 0.05, position: [0.55, -0.25, 0.15]}
    obstacles:
      - {shape: box, size: [0.26, 0.28, 0.02], position: [0.57, -0.25, 0.3]}
      - {shape: box, size: [0.26, 0.02, 0.3], position: [0.57, -0.38, 0.15]}
  - name: clutter_dev_2   # a lid 16 cm above and a wall on the left
    target: {shape: sphere, radius: 0.05, position: [0.35, 0.25, 0.35]}
    obstacles:
      - {shape: box, size: [0.24, 0.26, 0.02], position: [0.37, 0.25, 0.51]}
      - {shape: box, size: [0.24, 0.02, 0.5], position: [0.37, 0.38, 0.25]}
      - {shape: box, size: [0.06, 0.06, 0.12], position: [0.5, 0.0, 0.06]}
  - name: clutter_dev_3   # a far target in a compartment: lid 15 cm above, a back wall
    target: {shape: sphere, radius: 0.05, position: [0.75, 0.0, 0.35]}
    obstacles:
      - {shape: box, size: [0.26, 0.34, 0.02], position: [0.77, 0.0, 0.5]}
      - {shape: box, size: [0.02, 0.34, 0.5], position: [0.9, 0.0, 0.25]}
  - name: clutter_dev_4   # a high target under a lid 13 cm above
    target: {shape: sphere, radius: 0.05, position: [0.55, 0.25, 0.55]}
    obstacles:
      - {shape: box, size: [0.25, 0.28, 0.02], position: [0.57, 0.25, 0.68]}
      - {shape: box, size: [0.08, 0.08, 0.12], position: [0.6, -0.1, 0.06]}
  - name: clutter_dev_5   # a low target near the base, a lid 12 cm above, two boxes
    target: {shape: sphere, radius: 0.05, position: [0.35, -0.25, 0.15]}
    obstacles:
      - {shape: box, size: [0.24, 0.26, 0.02], position: [0.37, -0.25, 0.27]}
      - {shape: box, size: [0.06, 0.06, 0.08], position: [0.5, -0.05, 0.04]}
      - {shape: box, size: [0.06, 0.06, 0.08], position: [0.25, -0.05, 0.04]}
  - name: clutter_dev_6   # a low target beside a wall, a lid 16 cm above, a post on the other side
    target: {shape: sphere, radius: 0.05, position: [0.55, 0.0, 0.15]}
    obstacles:
      - {shape: box, size: [0.24, 0.38, 0.02], position: [0.57, 0.0, 0.31]}
      - {shape: box, size: [0.24, 0.02, 0.3], position: [0.57, 0.19, 0.15]}
      - {shape: box, size: [0.04, 0.04, 0.3], position: [0.66, -0.17, 0.15]}
  - name: clutter_dev_7   # a lid tilted towards the robot, 15 cm above, a post beside the target
    target: {shape: sphere, radius: 0.05, position: [0.75, -0.25, 0.35]}
    obstacles:
      - {shape: box, size: [0.24, 0.26, 0.02], position: [0.77, -0.25, 0.5], rpy: [0.0, -0.2, 0.2]}
      - {shape: box, size: [0.04, 0.04, 0.48], position: [0.8, -0.05, 0.24]}
  - name: clutter_dev_8   # a target on a shelf board 5 cm below it, a lid 15 cm above, a back wall
    target: {shape: sphere, radius: 0.05, position: [0.55, 0.25, 0.35]}
    obstacles:
      - {shape: box, size: [0.28, 0.3, 0.02], position: [0.57, 0.25, 0.5]}
      - {shape: box, size: [0.28, 0.3, 0.02], position: [0.57, 0.25, 0.24]}
      - {shape: box, size: [0.02, 0.3, 0.52], position: [0.72, 0.25, 0.26]}
  - name: clutter_dev_9   # a lid 19 cm above a low target, a wall on the left, a box in front
    target: {shape: sphere, radius: 0.05, position: [0.75, 0.25, 0.15]}
    obstacles:
      - {shape: box, size: [0.24, 0.3, 0.02], position: [0.77, 0.25, 0.34]}
      - {shape: box, size: [0.24, 0.02, 0.35], position: [0.77, 0.41, 0.175]}
      - {shape: box, size: [0.06, 0.08, 0.06], position: [0.6, 0.05, 0.03]}
