"""Train a method on the demonstrations, evaluate it, print the result table.

    python train.py                       # TRIC, K = 30, M = 60, N = 27, L_g on, grid scenes
    python train.py model.K=0 loss.alpha_g=0 data.M=20 data.N=9 seed=1
    python train.py model=dpl_mse
    python train.py -m experiment=fig5_samples
"""

from tric.core.collector import pause

pause()  # no garbage collection through the start-up's imports: frozen after them (tric.core.collector)

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from tric.runs.guard import main_guard, run_app  # noqa: E402
from tric.runs.jobs import train  # noqa: E402


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return main_guard(train, cfg)


if __name__ == "__main__":
    run_app(main)  # Hydra's own refusals: one line, exit code 2 (tric.runs.guard)
