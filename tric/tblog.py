"""TensorBoard and JSON logging of a run (event files and ``log.json`` in the run directory).

Scalars use ``/``-grouped names: ``loss/total``, ``loss/L_n``, ``loss/L_g``, ``loss/L1``,
``train/grad_norm``, ``train/n_active`` per L-BFGS iteration; ``eval/grasp_error_mean``,
``eval/success_rate``, ... at the end. Figures (also saved as PNG beside the events): the
sorted feature scores (Fig. 9), the landmark-pair score maps (Fig. 10) and the final grasps.
Weight histograms and the hyper-parameters with the final metrics (HParams tab) complete it.
The same scalars go to ``log.json`` so scripts can aggregate sweeps without TensorBoard.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from tric.evaluation import write_json

GRASP_PANELS = 15  # scenes per grasp picture


class RunLogger:
    """Collects a run's scalars and figures.

    Parameters
    ----------
    out_dir : Path
        The run directory.
    enabled : bool
        Write TensorBoard event files (the JSON log and PNGs are written regardless).
    """

    def __init__(self, out_dir, enabled: bool = True):
        self.out = Path(out_dir)
        self.scalars: dict[str, list] = {}
        self.writer = None
        if enabled:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(self.out))

    # ----------------------------------------------------------------- primitives
    def scalar(self, tag: str, value: float, step: int = 0) -> None:
        self.scalars.setdefault(tag, []).append([int(step), float(value)])
        if self.writer is not None:
            self.writer.add_scalar(tag, float(value), int(step))

    def figure(self, tag: str, fig, png_name: str | None = None, step: int = 0) -> None:
        from tric.viz import figure_to_image

        if png_name:
            fig.savefig(self.out / png_name, dpi=fig.dpi)
        if self.writer is not None:
            self.writer.add_image(tag, figure_to_image(fig), int(step), dataformats="HWC")
        import matplotlib.pyplot as plt

        plt.close(fig)

    def training_callback(self):
        """``callback(iteration, terms, grad_norm, n_active)`` for :func:`tric.training.train_cost`."""

        def cb(it, terms, grad_norm, n_active):
            for k in ("total", "L_n", "L_g", "L1"):
                if k in terms:
                    self.scalar(f"loss/{k}", terms[k], it)
            self.scalar("train/grad_norm", grad_norm, it)
            self.scalar("train/n_active", n_active, it)

        return cb

    def log_restarts(self, hist: dict) -> None:
        """The kept training's per-iteration scalars and every restart's selection numbers.

        ``hist`` is :func:`tric.pipeline.fit_method`'s history: a TRIC history's iterations are
        replayed through :meth:`training_callback` (the same tags as a live callback);
        ``select/imitation_error`` and ``select/final_loss`` get one point per restart (step =
        restart index) and ``select/selected`` the index kept.
        """
        if "iteration" in hist:
            cb = self.training_callback()
            for i, it in enumerate(hist["iteration"]):
                terms = {k: hist[k][i] for k in ("total", "L_n", "L_g", "L1") if hist[k][i] is not None}
                cb(it, terms, hist["grad_norm"][i], hist["n_active"][i])
        for r, row in enumerate(hist.get("restarts", [])):
            if row["imitation_error"] is not None:
                self.scalar("select/imitation_error", row["imitation_error"], r)
            self.scalar("select/final_loss", row["final_loss"], r)
        self.scalar("select/selected", hist.get("selected", 0))

    # ----------------------------------------------------------------- run summaries
    def _eval_scalars(self, results: dict) -> dict:
        s = results["summary"]
        keys = ("grasp_error_mean", "grasp_error_std", "success_rate", "collision_free_rate", "within_limits_rate")
        out = {f"eval/{k}": float(s[k]) for k in keys}
        for k, v in out.items():
            self.scalar(k, v)
        return out

    def _grasps(self, robot, ro, sb, scenes, results, pictures: bool, name: str):
        if not pictures:
            return
        from tric.viz import grasp_figure

        rows = results["scenes"]
        n = min(GRASP_PANELS, len(rows))
        titles = [f"{r['name']}: {r['grasp_error']:.2f}" for r in rows[:n]]
        fig = grasp_figure(robot, ro.q[:n, -1], list(scenes)[:n], titles=titles)
        self.figure(f"eval/{name}_grasps", fig, f"grasps_{name}.png")
        from tric.viz import grasp_scene, save_glb

        save_glb(grasp_scene(robot, ro.q[:, -1], list(scenes)), self.out / f"grasps_{name}.glb")

    def log_run(self, cfg, method, parts, results, ro, sb, robot, scenes, pictures: bool = True) -> None:
        """Everything after training: weights, feature figures, grasps, eval metrics, hparams."""
        metrics = self._eval_scalars(results)
        if parts["method"] == "tric":
            cost = method.cost
            if self.writer is not None:
                for pname, p in cost.named_parameters():
                    self.writer.add_histogram(f"weights/{pname}", p.detach().cpu(), 0)
            from tric.plots import feature_scores_figure, landmark_pair_maps_figure
            from tric.training import active_features

            scores = cost.scores().detach().cpu()
            names = parts["pre"].names
            self.figure("features/scores", feature_scores_figure(scores, names), "feature_scores.png")
            self.figure("features/pair_maps", landmark_pair_maps_figure(scores, names), "feature_pair_maps.png")
            act = active_features(scores)
            results.setdefault("features", {})["active_95"] = int(act.to(torch.int64).sum())
            order = scores.argsort(descending=True)[:20].tolist()
            results["features"]["top"] = [[names[i], float(scores[i])] for i in order]
        self._grasps(robot, ro, sb, scenes, results, pictures, parts["method"])
        if self.writer is not None:
            hp = {"method": parts["method"], "K": int(cfg.model.get("K", -1)), "M": int(cfg.data.M),
                  "N": int(cfg.data.N), "alpha_n": float(cfg.loss.alpha_n), "alpha_g": float(cfg.loss.alpha_g),
                  "alpha_w": float(cfg.loss.alpha_w), "seed": int(cfg.seed),
                  "restarts": int(cfg.train.get("restarts", 1)),
                  "prune_threshold": float(cfg.model.get("prune_threshold", -1)),
                  "range_floor": float(cfg.model.get("range_floor", -1)),
                  "reduction": str(cfg.loss.get("reduction", "mean")),
                  "joints": bool(cfg.get("features", {}).get("joints", False)),
                  "sigma": float(cfg.data.sigma), "single_joint": float(cfg.data.get("single_joint", 0.0)),
                  "fingers_only": float(cfg.data.get("fingers_only", 0.0)),
                  "fingers_steps": int(cfg.data.get("fingers_steps", 0)),
                  "data_seed": int(cfg.data.get("seed", 0)), "holdout": int(cfg.data.get("holdout", 0)),
                  "holdout_fold": int(cfg.data.get("holdout_fold", 0))}
            self.writer.add_hparams(hp, {f"hparam/{k.split('/')[1]}": v for k, v in metrics.items()},
                                    run_name="hparams")

    def log_evaluation(self, method, results, ro, sb, robot, scenes, pictures: bool = True) -> None:
        self._eval_scalars(results)
        self._grasps(robot, ro, sb, scenes, results, pictures, method.name)

    def close(self) -> None:
        write_json({"scalars": self.scalars}, self.out / "log.json")
        if self.writer is not None:
            self.writer.close()


def read_log(path) -> dict:
    """Read a run's ``log.json``."""
    return json.loads(Path(path).read_text())
