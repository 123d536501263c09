# Final validation set (issue 11), drawn once with a new seed (1003) after every choice was frozen:
# 15 sphere centres uniform in the training box, as `validation`. Scored once, reported on its own.
name: validation_final
kind: uniform
box:
  low: [0.35, -0.25, 0.15]
  high: [0.75, 0.25, 0.55]
radius: 0.05
count: 15
seed: 1003
