"""Score a method on a scene set with the evaluator every method uses; writes results.json.

    python evaluate.py method=teacher scene=validation
    python evaluate.py checkpoint=outputs/DATE/TIME scene=validation
    python evaluate.py checkpoint=RUN_DIR eval.scenes_file=my_scenes.yaml
"""

from tric.core.collector import pause

pause()  # no garbage collection through the start-up's imports: frozen after them (tric.core.collector)

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from tric.runs.guard import main_guard, run_app  # noqa: E402
from tric.runs.jobs import evaluate  # noqa: E402


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return main_guard(evaluate, cfg)


if __name__ == "__main__":
    run_app(main)  # Hydra's own refusals: one line, exit code 2 (tric.runs.guard)
