scenes: validation     # the scene set a training run is evaluated on
scenes_file: null      # or a scene file (tric.scenes format); overrides `scenes`
pictures: true         # grasp pictures (PNG, TensorBoard) and the 3D scene of the final grasps (.glb)
