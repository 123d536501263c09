"""The jobs behind train.py and evaluate.py: the data set, fitting with restarts, the one evaluator, checkpoints, logging, caches, the config schema and the planner."""
