# Direct policy learning with the loss of Eq. (2) (Howard et al. 2009)
name: dpl_howard
loss: howard
hidden: 60
precision: 1000.0
prune_threshold: 0.98
range_floor: 0.3       # m: as TRIC (conf/model/tric.yaml): every method sees the same preprocessing
