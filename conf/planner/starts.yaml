# Several descents of the method's cost per scene, the lowest end kept (tric.runs.multistart; beyond the paper):
# the home posture and starts - 1 draws of it with the arm's joints perturbed, each reached from home along a tracked
# straight line, then the method's own controller for control.steps cycles; the end with the lowest cost of the
# method (f o phi for TRIC) is kept. Only the keys below are read; another planner setting given with it is an error.
name: starts
starts: 8                # candidates per scene, the descent from home included
start_sigma: 0.3         # rad: N(0, sigma^2) on the arm's joints (the hand keeps its pre-shape), redrawn until valid;
                         # 0.3 chosen on cylinder_dev (session 18, benchmarks/cylinder_checks_5.sh: 139/140 against 138 with 0.2)
seed: 0                  # the draws' generator (one draw for all scenes of an evaluation, in their order)
track_speed: 0.04        # rad per cycle along the line from home to a start (the velocity limit is 0.05)
track_precision: 1000.0  # precision of the tracking task
settle: 20               # cycles holding the start before the method takes over
