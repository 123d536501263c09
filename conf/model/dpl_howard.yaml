# Direct policy learning with the loss of Eq. (2) (Howard et al. 2009)
name: dpl_howard
loss: howard
hidden: 60
precision: 1000.0
prune_threshold: 0.98
range_floor: 0.0       # m: features with a smaller range map into part of [0, 1] (0: plain rescaling, Sec. 4.1)
