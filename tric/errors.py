"""Exceptions raised for bad input: one clear message naming the file and the problem."""


class RobotModelError(ValueError):
    """A URDF that cannot be parsed or does not describe a robot tric can use."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
