# Direct policy learning with the loss of Eq. (1)
name: dpl_mse
loss: mse
hidden: 60
precision: 1000.0       # precision of the policy's step in the controller core
prune_threshold: 0.98
range_floor: 0.3       # m: as TRIC (conf/model/tric.yaml): every method sees the same preprocessing
