"""The hand-designed implicit-surface grasp controller that makes the demonstrations."""
