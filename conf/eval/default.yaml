scenes: validation     # the scene set a training run is evaluated on
scenes_file: null      # or a scene file (tric.core.scenes format); overrides `scenes`
pictures: true         # the run's pictures (PNG, TensorBoard): feature scores and pair maps (Figs. 9-10), final grasps
                       # and their 3D scene (.glb), rollout curves; false: none drawn, the same numbers (large sweeps)
physics: true          # the MuJoCo hold test per scene (tric.core.physics): about 0.1 s a scene, ~1.5 s for 15
success: both          # what `success` means: geometric (grasp error < 0.25, collision-free with the pad allowance, in limits),
                       # physics (the hold test, in limits) or both (results/discussion/physics.md: geometric alone passes fingers 5-30 mm inside the object)
