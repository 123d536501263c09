"""TRIC: the learned cost f (Eq. 17), its losses (Eq. 11-16), the fit, and the controller that descends it (Eq. 8-10)."""
