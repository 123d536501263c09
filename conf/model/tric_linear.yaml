# The linear TRIC cost (K = 0), as its own choice so that sweeps can list it beside the others
defaults:
  - tric
  - _self_

K: 0
