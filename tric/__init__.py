"""tric: Task Space Retrieval Using Inverse Feedback Control (Jetchev & Toussaint, ICML 2011)."""

__version__ = "0.1.0"
