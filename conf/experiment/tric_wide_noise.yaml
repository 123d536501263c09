# @package _global_
# TRIC with wider noisy samples and a floor on the feature rescaling: a variant that was more
# robust across training seeds than the paper's settings (BENCHMARKS.md / the closing notes of
# the TRIC issue give the measurements). Deviations from the paper: sigma 0.1 rad instead of
# 0.05; 30 % of the samples perturb one joint only (as in the lab's script); features whose range
# over the data is below 0.3 m are not stretched to [0, 1].
data:
  sigma: 0.1
  single_joint: 0.3
model:
  range_floor: 0.3
