# python train.py [overrides]: train a method on the training scenes, evaluate it, print the table.
defaults:
  - robot: lwa3_sdh
  - scene: grid          # training scenes (grid: the paper's 27 demonstrations)
  - data: default
  - model: tric
  - loss: default
  - train: default
  - control: default
  - teacher: default
  - eval: default
  - logger: tensorboard
  - experiment: null
  - _self_

seed: 0          # training seed (cost / policy initialisation)
threads: 1       # torch intra-op threads (1: small batched steps run faster without thread hand-offs)
