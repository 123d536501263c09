# Final test set of the Panda (robot=panda), drawn once with a new seed (3001) and scored once, after the Panda's
# training defaults were re-chosen on folds of panda_grid (results/discussion/panda.md): panda_validation was seen
# by the earlier choice. 15 sphere centres uniform in panda_grid's box, as panda_validation.
name: panda_final
kind: uniform
box:
  low: [0.35, -0.2, 0.15]
  high: [0.6, 0.2, 0.4]
radius: 0.03
count: 15
seed: 3001
