# Schunk LWA 3 arm + SDH hand (urdf/README.md): the robot description (tric.core.description).
name: lwa3_sdh
urdf: lwa3_sdh.urdf        # a bare name: the bundled urdf/ file; or a path to another URDF
dof: 14
landmarks:                 # the paper's a2..a8 (Sec. 4.1); each tip/digit frame's z axis is its pad normal
  tips: [tip_1, tip_2, tip_3]          # finger 1, finger 2, thumb
  digits: [digit_1, digit_2, digit_3]  # their lower digits, same order
  palm: palm_center                    # z: approach, x: closing direction
hand:
  links: [sdh_finger_11_link, sdh_finger_12_link, sdh_finger_13_link, sdh_finger_21_link, sdh_finger_22_link,
          sdh_finger_23_link, sdh_thumb_1_link, sdh_thumb_2_link, sdh_thumb_3_link]   # may touch the target
  joints: [sdh_knuckle_joint, sdh_finger_12_joint, sdh_finger_13_joint, sdh_finger_22_joint, sdh_finger_23_joint,
           sdh_thumb_2_joint, sdh_thumb_3_joint]
# start posture of every method: arm with the hand 0.7 m up in front of the shoulder, palm forward-down;
# knuckle at 60 degrees (fingers 120 degrees apart), fingers opened
home: [0.0, 0.52, 0.0, -1.06, 0.0, -1.57, 0.0, 1.0471975511965976, -0.35, 0.35, -0.35, 0.35, -0.35, 0.35]
collision:
  table_exempt: [arm_0_link, arm_1_link]   # base column and shoulder stand on the table
  self_exclusions:   # neighbours around one joint module that only the capsules' overshoot brings into contact
    - [arm_2_link, arm_4_link]             # upper arm / forearm around the elbow module
    - [arm_4_link, arm_6_link]             # forearm / wrist link around the wrist module
    - [sdh_palm_link, sdh_finger_12_link]  # proximal phalanges pivot above the palm:
    - [sdh_palm_link, sdh_finger_22_link]  # only the capsules' overshoot can touch it
    - [sdh_palm_link, sdh_thumb_2_link]
  pad_allowance: 0.03       # m: the finger capsules reach 6-7 mm beyond the pads and 17 mm beyond their ends
  splits: {sdh_palm_link: 3}   # one capsule would inflate the flat palm's top face by 32 mm, three by 3.9 mm
teacher:
  pre_shapes:        # the knuckle's posture target: centric grasp for spheres, parallel grasp (two fingers
    sphere: {sdh_knuckle_joint: 1.0471975511965976}   # against the thumb) for cylinders and boxes
    cylinder: {sdh_knuckle_joint: 0.0}
    box: {sdh_knuckle_joint: 0.0}
  pre_shape_precision: {sdh_knuckle_joint: 0.1}   # posture precision of the knuckle (10 holds the pre-shape firmly)
