"""tric: Task Space Retrieval Using Inverse Feedback Control (Jetchev & Toussaint, ICML 2011)."""

__version__ = "0.1.0"

from tric.core.paths import register_resolvers as _register_resolvers  # noqa: E402

_register_resolvers()  # ${tric_name:...} and ${unique_dir:...} in the run and sweep directories of conf/config.yaml
