# Evaluation of the Panda (robot=panda selects it): the default evaluation on the Panda's validation set
defaults:
  - default
  - _self_
scenes: panda_validation
