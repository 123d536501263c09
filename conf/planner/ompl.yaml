# The global planner of tric.runs.planning (planner=ompl): goal postures by batched descent of the method's cost
# from random collision-free starts, an OMPL joint-space path home -> pre-grasp, then the method closes the grasp.
name: ompl
algorithm: LBKPIECE1     # an OMPL geometric planner: LBKPIECE1 (lazy: motions checked once a path is found), RRTConnect, RRT, BITstar, RRTstar, InformedRRTstar, PRM, KPIECE1, ...
time_limit: 10.0         # CPU s (this process, one core) of OMPL search per scene, all goals together; no path: the scene fails
seed: 0                  # the random starts (per scene) and OMPL's RNG (once per process); see results/discussion/clutter.md on determinism
pool: 20000              # random configurations screened (one batched FK, then clearance of those near the target)
starts: 48               # at most this many descents, run at once as one batch
descent_steps: 80        # control cycles of each descent
goals: 4                 # lowest-cost goals kept: straight lines to them tried best first, then one OMPL search to all
pre_distance: [0.08, 0.12]  # m: pre-grasps = the descent's last cycles with the palm this far from the target, nearest first (straight lines to the nearest first, then one search to all)
start_radius: 0.25       # m: starts have the palm between the nearest pre_distance and this from the target surface
margin_fraction: 0.5     # a valid state keeps every pair at this fraction of the controller's margin of its kind
resolution: 0.03         # rad: the motion checker's largest joint change between checked states
hand_space: hull         # hull: the search samples the hand's joints only between their start and pre-grasp values (+-0.05 rad); limits: the whole range
checker: mujoco          # who answers the validity queries: mujoco (the collision model's capsules, pairs and thresholds in MuJoCo's engine, ~0.09 ms a state) or torch (the batched torch model, ~5 ms a state)
range: 0.0               # rad: the longest extension of the search (0: OMPL's default, a fifth of the space's extent)
simplify: 0.5            # s of OMPL path simplification (0: none)
track_speed: 0.04        # rad per cycle of the tracking reference along the path (the velocity limit is 0.05)
track_precision: 1000.0  # precision of the tracking task
settle: 20               # cycles holding the pre-grasp before the method takes over
close_steps: 200         # cycles of the method's own controller after that
