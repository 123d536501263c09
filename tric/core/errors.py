"""Exceptions raised for bad input: one clear message naming the file and the problem."""


class RobotModelError(ValueError):
    """A URDF that cannot be parsed or does not describe a robot tric can use."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = " ".join(str(problem).split())  # one line, whatever a parser put in it
        super().__init__(f"{self.path}: {self.problem}")
