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
axis_alignment: 100.0              # cylinders: palm approach and closing directions across the axis
axis_centering: 1000.0             # cylinders: the palm at the middle of the cylinder's length
line_search: true                   # step fraction by the cycle's exact task objective (tric.methods.teacher.controller.Teacher.merit)
step_cost: 0.2                      # weight of ||dq||^2 in that objective (the controller core's damping)
# the grasp's pre-shape (posture targets per object kind, their precisions) is the robot's: conf/robot/NAME.yaml, teacher
