# Task-space features (tric.core.features.TaskFeatures): the 224 landmark-pair features of Eq. (18)
joints: false   # true: append the 14 joint angles q (the lab's GetFeatures did; Jacobian the identity)
