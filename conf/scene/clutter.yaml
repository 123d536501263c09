# Clutter (tric.runs.planning, planner=ompl): 10 spheres under lids or shelf boards, beside walls, among boxes.
# Each admits a grasp: the planner with the teacher's cost finds one (results/discussion/clutter.md);
# the local controllers stop at the clutter in most. Scene-file format (tric.core.scenes), written out inline.
name: clutter
kind: list
scenes:
  - name: clutter_0   # the README's plate, widened: a lid 15 cm above the target
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}
    obstacles:
      - {shape: box, size: [0.3, 0.3, 0.02], position: [0.52, 0.0, 0.45]}
      - {shape: box, size: [0.06, 0.06, 0.1], position: [0.45, 0.2, 0.05]}
  - name: clutter_1   # the issue's case: a lid 12 cm above the target
    target: {shape: sphere, radius: 0.05, position: [0.55, 0.1, 0.25]}
    obstacles:
      - {shape: box, size: [0.25, 0.3, 0.02], position: [0.55, 0.1, 0.37]}
      - {shape: box, size: [0.08, 0.08, 0.08], position: [0.4, -0.15, 0.04]}
  - name: clutter_2   # a shelf compartment open to the robot: lid, two side walls, a back wall
    target: {shape: sphere, radius: 0.05, position: [0.6, -0.1, 0.2]}
    obstacles:
      - {shape: box, size: [0.3, 0.38, 0.02], position: [0.62, -0.1, 0.4]}
      - {shape: box, size: [0.3, 0.02, 0.39], position: [0.62, 0.09, 0.195]}
      - {shape: box, size: [0.3, 0.02, 0.39], position: [0.62, -0.29, 0.195]}
      - {shape: box, size: [0.02, 0.38, 0.39], position: [0.78, -0.1, 0.195]}
  - name: clutter_3   # a lid and a wall on the left
    target: {shape: sphere, radius: 0.05, position: [0.45, 0.15, 0.3]}
    obstacles:
      - {shape: box, size: [0.25, 0.25, 0.02], position: [0.47, 0.15, 0.44]}
      - {shape: box, size: [0.25, 0.02, 0.3], position: [0.47, 0.27, 0.15]}
      - {shape: box, size: [0.07, 0.07, 0.12], position: [0.6, 0.0, 0.06]}
      - {shape: box, size: [0.06, 0.06, 0.06], position: [0.35, -0.05, 0.03]}
  - name: clutter_4   # a lid and a wall on the right
    target: {shape: sphere, radius: 0.05, position: [0.55, -0.15, 0.35]}
    obstacles:
      - {shape: box, size: [0.25, 0.28, 0.02], position: [0.57, -0.15, 0.5]}
      - {shape: box, size: [0.25, 0.02, 0.35], position: [0.57, -0.28, 0.175]}
      - {shape: box, size: [0.08, 0.08, 0.15], position: [0.45, 0.05, 0.075]}
  - name: clutter_5   # a low target under a lid between two walls, boxes on the table
    target: {shape: sphere, radius: 0.05, position: [0.5, 0.15, 0.18]}
    obstacles:
      - {shape: box, size: [0.22, 0.26, 0.02], position: [0.52, 0.15, 0.32]}
      - {shape: box, size: [0.22, 0.02, 0.31], position: [0.52, 0.29, 0.155]}
      - {shape: box, size: [0.22, 0.02, 0.31], position: [0.52, 0.01, 0.155]}
      - {shape: box, size: [0.06, 0.06, 0.08], position: [0.4, -0.1, 0.04]}
      - {shape: box, size: [0.06, 0.06, 0.08], position: [0.65, -0.05, 0.04]}
  - name: clutter_6   # a lid and a low wall in front of the target
    target: {shape: sphere, radius: 0.05, position: [0.6, 0.0, 0.3]}
    obstacles:
      - {shape: box, size: [0.25, 0.3, 0.02], position: [0.62, 0.0, 0.47]}
      - {shape: box, size: [0.02, 0.3, 0.2], position: [0.47, 0.0, 0.1]}
      - {shape: box, size: [0.06, 0.06, 0.1], position: [0.75, 0.2, 0.05]}
  - name: clutter_7   # a tilted lid over the target and boxes beside it
    target: {shape: sphere, radius: 0.05, position: [0.45, -0.1, 0.25]}
    obstacles:
      - {shape: box, size: [0.24, 0.26, 0.02], position: [0.47, -0.1, 0.41], rpy: [0.2, 0.0, 0.3]}
      - {shape: box, size: [0.08, 0.08, 0.14], position: [0.47, 0.08, 0.07]}
      - {shape: box, size: [0.08, 0.08, 0.14], position: [0.47, -0.28, 0.07]}
  - name: clutter_8   # a high target under a shelf board, a wall behind it
    target: {shape: sphere, radius: 0.05, position: [0.6, 0.1, 0.45]}
    obstacles:
      - {shape: box, size: [0.3, 0.35, 0.02], position: [0.62, 0.1, 0.63]}
      - {shape: box, size: [0.02, 0.35, 0.64], position: [0.78, 0.1, 0.32]}
      - {shape: box, size: [0.3, 0.35, 0.02], position: [0.62, 0.1, 0.34]}
  - name: clutter_9   # a lid on a wall at the left, a post at the right and a box in front
    target: {shape: sphere, radius: 0.05, position: [0.6, 0.0, 0.2]}
    obstacles:
      - {shape: box, size: [0.24, 0.38, 0.02], position: [0.62, 0.0, 0.38]}
      - {shape: box, size: [0.24, 0.02, 0.37], position: [0.62, 0.19, 0.185]}
      - {shape: box, size: [0.04, 0.04, 0.37], position: [0.72, -0.17, 0.185]}
      - {shape: box, size: [0.06, 0.1, 0.06], position: [0.45, 0.0, 0.03]}
