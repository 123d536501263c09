"""The layer every other one builds on: the robot and its description, kinematics and features, geometry, scenes and the world's collision model, the motion-rate controller, the grasp judges."""
