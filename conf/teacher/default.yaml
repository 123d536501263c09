# Task precisions of the teacher (tric.methods.teacher.controller.TeacherConfig)
scale: 10.0
gain: 0.1
palm_offset: 0.05
palm: 1000.0
opposition: 10.0
zero_level: 2000.0
tip_alignment: 1000.0
digit_alignment: 300.0
posture: 0.1
knuckle_sphere: 1.0471975511965976   # posture target of the knuckle for spheres (centric grasp)
knuckle_elongated: 0.0               # and for cylinders and boxes (parallel grasp)
axis_alignment: 100.0              # cylinders: palm approach and closing directions across the axis
axis_centering: 1000.0             # cylinders: the palm at the middle of the cylinder's length
knuckle_precision: 0.1              # posture precision of the knuckle (10 holds the pre-shape firmly)
line_search: true                   # step fraction by the cycle's exact task objective (tric.methods.teacher.controller.Teacher.merit)
step_cost: 0.2                      # weight of ||dq||^2 in that objective (the controller core's damping)
