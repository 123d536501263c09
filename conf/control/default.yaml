# Controller core (tric.core.control.ControllerConfig), shared by every method
steps: 200
record_every: 5
damping: 0.2
max_step: 0.05
limit_margin: 0.1
limit_precision: 1000.0
collision_margin: 0.03     # m, robot vs. table and obstacles
target_margin: 0.01        # m, palm and arm vs. the target
self_margin: 0.01          # m, robot vs. itself
contact_margin: 0.005       # m, fingers vs. the target beyond the pad allowance (a finger touching early slides, not sticks)
collision_precision: 10000.0
prior_gain: 0.5
backtrack: [1.0, 0.5, 0.25, 0.1]
merit_fractions: [1.0, 0.5, 0.25, 0.1, 0.03, 0.01, 0.003]
recover: true              # a cycle whose step the safety check cuts to 0 takes the priors' own step (out of the margins) instead
