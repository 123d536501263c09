"""tric: Task Space Retrieval Using Inverse Feedback Control (Jetchev & Toussaint, ICML 2011)."""

__version__ = "0.1.0"

from tric.runs.guard import register_resolvers as _register_unique_dir  # noqa: E402
from tric.core.paths import register_resolvers as _register_resolvers  # noqa: E402

_register_resolvers()  # ${tric_name:...} in the run and sweep directories of conf/config.yaml
_register_unique_dir()  # ${unique_dir:...}: run directories created exclusively (console scripts too)
