# Schunk LWA 3 arm + SDH hand (urdf/README.md). urdf: null is the bundled file.
name: lwa3_sdh
urdf: null
dof: 14
landmarks: [tip_1, tip_2, tip_3, digit_1, digit_2, digit_3, palm_center]
collision:
  table_exempt: [arm_0_link, arm_1_link]
