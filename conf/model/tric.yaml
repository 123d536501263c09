# The learned cost of Eqs. (19)-(20) and its controller (Eq. 8-10)
name: tric
K: 30              # sigmoid units; 0 is the linear model
delta1: 1000.0     # Eq. (8) precision
delta2: 0.03       # Eq. (8) decrease of f per control cycle
contact_margin: null   # m: the learned controller's own finger prior in C_prior (null: control.contact_margin,
                       # which the teacher's demonstrations use); the restart selection and evaluation use it
prune_threshold: 0.98   # correlation above which a feature is redundant (Sec. 4.1)
range_floor: 0.3       # m: features with a smaller range are divided by 0.3 m, not stretched to [0, 1] (tric.core.features.FeaturePreprocessor)
