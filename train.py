"""Train a method on the demonstrations, evaluate it, print the result table.

    python train.py                       # TRIC, K = 30, M = 60, N = 27, L_g on, grid scenes
    python train.py model.K=0 loss.alpha_g=0 data.M=20 data.N=9 seed=1
    python train.py model=dpl_mse
    python train.py -m experiment=fig5_samples
"""

import hydra
from omegaconf import DictConfig

from tric.runs.guard import main_guard, run_app
from tric.runs.jobs import train


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return main_guard(train, cfg)


if __name__ == "__main__":
    run_app(main)  # Hydra's own refusals: one line, exit code 2 (tric.runs.guard)
