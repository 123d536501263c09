# Scenes from a scene file (format: the docstring of tric.core.scenes): scene=file scene.path=PATH
name: file
kind: file
path: ???
