"""The methods that produce grasp controllers: the teacher, TRIC (the learned cost) and the DPL baselines; one folder each, registered in :mod:`tric.methods.registry`."""
