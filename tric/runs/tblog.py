"""TensorBoard and JSON logging of a run (event files and ``log.json`` in the run directory).

What a run directory shows in TensorBoard (``tensorboard --logdir multirun/DATE/TIME``; run
names come from the overrides, ``conf/config.yaml``'s run and sweep directories):

* Scalars, written live while L-BFGS runs: ``loss/total``, ``loss/L_n``, ``loss/L_g``,
  ``loss/L1``, ``train/grad_norm``, ``train/n_active`` per iteration. With ``train.restarts``
  > 1 every restart writes its own run, ``RUN/restarts/<r>_seed<s>``; the kept one is renamed
  ``..._kept`` once chosen and its curves are also in the run itself. ``select/*``: each
  restart's imitation error and final loss (step = restart index).
* ``rollout/*``: per control cycle on the evaluation scenes, the learned cost f (TRIC), the
  mean fingertip distance to the target surface and the clearance (mean and worst over scenes);
  the figure ``pictures/rollout_curves`` has every scene's curves.
* HParams: the method and every setting a shipped experiment varies (:data:`HPARAMS`), with the
  evaluation metrics (``score/*``, written once, only there and in ``log.json``).
* Text ``config``: the resolved config. Images (``pictures/*``, sorted after the loss curves):
  the feature scores (Fig. 9), the landmark-pair maps (Fig. 10), the final grasps (each scene
  marked success or failure), the rollout curves (also PNG beside the events).

The same scalars go to ``log.json`` so scripts can aggregate sweeps without TensorBoard.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import torch

from tric.runs.background import Background, cancel_unread
from tric.runs.evaluation import write_json

GRASP_PANELS = 15  # scenes per grasp picture
SCORE_KEYS = ("grasp_error_mean", "grasp_error_std", "success_rate", "geometric_success_rate",
              "collision_free_with_pad_allowance_rate", "within_limits_rate", "physics_success_rate",
              "epsilon_mean", "force_closure_rate", "max_penetration_mean_m", "safety_interventions_mean")
HPARAMS = {  # HParams column -> config key (a swept or set key of conf/experiment/*.yaml; absent keys are left out)
    "K": "model.K", "M": "data.M", "N": "data.N", "alpha_n": "loss.alpha_n", "alpha_g": "loss.alpha_g",
    "alpha_w": "loss.alpha_w", "sigma": "data.sigma", "single_joint": "data.single_joint",
    "range_floor": "model.range_floor", "iterations": "train.iterations", "restarts": "train.restarts",
    "seed": "seed", "data_seed": "data.seed", "scene": "scene.name", "eval_scenes": "eval.scenes",
    "eval_scenes_file": "eval.scenes_file", "demonstrations": "data.demonstrations",
    "prune_threshold": "model.prune_threshold", "reduction": "loss.reduction", "joints": "features.joints",
    "fingers_only": "data.fingers_only", "fingers_steps": "data.fingers_steps", "holdout": "data.holdout",
    "holdout_fold": "data.holdout_fold", "physics": "eval.physics", "success": "eval.success",
    "planner": "planner.name", "delta2": "model.delta2", "steps": "control.steps", "demo_steps": "data.demo_steps",
    "contact_margin": "control.contact_margin", "model_contact_margin": "model.contact_margin",
    "starts": "data.starts", "start_sigma": "data.start_sigma", "offending_rounds": "train.offending_rounds",
    "offending_states": "train.offending_states", "offending_at": "train.offending_at",
    "offending_weight": "train.offending_weight", "offending_keep": "train.offending_keep",
    "planner_starts": "planner.starts", "planner_start_sigma": "planner.start_sigma",
}


class RunLogger:
    """Collects a run's scalars and figures.

    Parameters
    ----------
    out_dir : Path
        The run directory.
    enabled : bool
        Write TensorBoard event files (the JSON log and PNGs are written regardless).
    pictures : bool
        Draw the run's pictures (``eval.pictures``): the feature scores and landmark-pair maps, the final grasps and
        their glTF scene, the rollout curves. Without them the scalars, histograms and ``results.json``'s numbers
        are the same; a large sweep saves the drawing.
    """

    def __init__(self, out_dir, enabled: bool = True, pictures: bool = True):
        self.out = Path(out_dir)
        self.pictures = bool(pictures)
        self.scalars: dict[str, list] = {}
        self.writer = None
        self._restart_writers: dict[int, tuple] = {}  # r -> (writer, folder)
        self._live_main = False  # the kept training's curves were written live into the run itself
        self._pending: dict[str, Background] = {}  # "cost", "grasps" -> pictures being drawn (start_*_pictures)
        if enabled:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(self.out))

    # ----------------------------------------------------------------- primitives
    def scalar(self, tag: str, value: float, step: int = 0, tensorboard: bool = True) -> None:
        """``value`` at ``step`` into ``log.json`` and (``tensorboard``) the event file."""
        self.scalars.setdefault(tag, []).append([int(step), float(value)])
        if self.writer is not None and tensorboard:
            self.writer.add_scalar(tag, float(value), int(step))

    def figure(self, tag: str, fig, png_name: str | None = None, step: int = 0) -> None:
        """Draw ``fig`` once into ``<run>/<png_name>`` and the event file's image ``tag`` (:meth:`add_pictures`)."""
        if png_name or self.writer is not None:
            self.add_pictures([picture(tag, fig, png_name, step)])
        else:
            import matplotlib.pyplot as plt

            plt.close(fig)

    def add_pictures(self, pictures) -> None:
        """Write drawn :class:`Picture` s: each one's PNG bytes into ``<run>/<png_name>`` (when it has one) and, as they
        are, as the event file's image ``tag`` (one encoding for both)."""
        for p in pictures:
            if p.png_name:
                (self.out / p.png_name).write_bytes(p.png)
            if self.writer is not None:
                from tensorboard.compat.proto.summary_pb2 import Summary

                image = Summary.Image(height=p.height, width=p.width, colorspace=4, encoded_image_string=p.png)
                self.writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=p.tag, image=image)]),
                                                           int(p.step))

    def text(self, tag: str, markdown: str) -> None:
        if self.writer is not None:
            self.writer.add_text(tag, markdown, 0)

    def log_config(self, yaml_text: str) -> None:
        """The resolved config as TensorBoard text (indented: shown verbatim)."""
        self.text("config", "\n".join("    " + line for line in yaml_text.splitlines()))

    def training_callback(self, writer=None, bar=None):
        """``callback(iteration, terms, grad_norm, n_active)`` for :func:`tric.methods.tric.fit.train_cost`.

        Writes to the run (and ``log.json``) when ``writer`` is None, else to ``writer`` only;
        ``bar`` (:func:`tric.core.progress.bar`) advances once per iteration.
        """

        def put(tag, value, it):
            if writer is None:
                self.scalar(tag, value, it)
            else:
                writer.add_scalar(tag, float(value), int(it))

        def cb(it, terms, grad_norm, n_active):
            for k in ("total", "L_n", "L_g", "L1"):
                if k in terms and terms[k] is not None:
                    put(f"loss/{k}", terms[k], it)
            put("train/grad_norm", grad_norm, it)
            put("train/n_active", n_active, it)
            if bar is not None:
                bar.update()
                if terms.get("total") is not None:
                    bar.set_postfix_str(f"loss {terms['total']:.4g}", refresh=False)

        return cb

    def restart_callback(self, r: int, seed: int, restarts: int, bar=None):
        """The live callback of restart ``r`` (seed ``seed``) of ``restarts``.

        One restart writes into the run itself; several write each into ``restarts/<r>_seed<s>``
        (:meth:`mark_kept` names the kept one once chosen).
        """
        if restarts == 1 or self.writer is None:
            cb = self.training_callback(None if restarts == 1 else _NullWriter(), bar)
            if restarts > 1:
                return cb

            def live(*args):  # the run's own curves come live (no replay), once a training calls back
                self._live_main = True
                cb(*args)

            return live
        from torch.utils.tensorboard import SummaryWriter

        folder = self.out / "restarts" / f"{r}_seed{seed}"
        w = SummaryWriter(log_dir=str(folder))
        self._restart_writers[r] = (w, folder)
        return self.training_callback(w, bar)

    def mark_kept(self, kept: int) -> None:
        """Close the restarts' writers; rename the kept restart's folder ``<r>_seed<s>_kept``."""
        for r, (w, folder) in sorted(self._restart_writers.items()):
            w.close()
            if r == kept and folder.is_dir():
                folder.rename(folder.with_name(folder.name + "_kept"))
        self._restart_writers.clear()

    def log_restarts(self, hist: dict) -> None:
        """The kept training's per-iteration scalars and every restart's selection numbers.

        ``hist`` is :func:`tric.runs.fitting.fit_method`'s history. Unless the kept training already
        wrote its curves live into the run (one restart), a TRIC history's iterations are
        replayed through :meth:`training_callback` (the same tags); ``select/imitation_error``
        and ``select/final_loss`` get one point per restart (step = restart index),
        ``select/selected`` (``log.json`` only) the index kept, and a text table marks the kept restart.
        """
        if "iteration" in hist and not self._live_main:
            cb = self.training_callback()
            for i, it in enumerate(hist["iteration"]):
                terms = {k: hist[k][i] for k in ("total", "L_n", "L_g", "L1") if hist[k][i] is not None}
                cb(it, terms, hist["grad_norm"][i], hist["n_active"][i])
        rows = hist.get("restarts", [])
        for r, row in enumerate(rows):
            if row["imitation_error"] is not None:
                self.scalar("select/imitation_error", row["imitation_error"], r)
            self.scalar("select/final_loss", row["final_loss"], r)
        self.scalar("select/selected", hist.get("selected", 0), tensorboard=False)  # TensorBoard: the text table
        if len(rows) > 1:
            sel = hist.get("selected", 0)
            lines = ["| restart | seed | final loss | imitation error | kept |", "|---|---|---|---|---|"]
            lines += [f"| {r} | {row['seed']} | {row['final_loss']:.5g} | {row['imitation_error']:.5g} | "
                      f"{'**kept**' if r == sel else ''} |" for r, row in enumerate(rows)]
            self.text("restarts", "\n".join(lines))

    # ----------------------------------------------------------------- run summaries
    def _eval_scalars(self, results: dict) -> dict:
        """The evaluation metrics ``score/*`` (once; HParams shows them) -> ``{tag: value}``."""
        s = results["summary"]
        out = {f"score/{k}": float(s[k]) for k in SCORE_KEYS if k in s}
        for k, v in out.items():
            self.scalar(k, v)
        return out

    def log_rollout_curves(self, curves: dict, names) -> None:
        """Per-cycle curves of the evaluation rollout (:func:`rollout_curves`): scalars and a figure."""
        import numpy as np

        for key, arr in curves.items():
            a = np.asarray(arr, dtype=np.float64)
            if a.size == 0:
                continue
            mean, worst = a.mean(0), (a.min(0) if key == "clearance" else a.max(0))
            stride = max(1, a.shape[1] // 200)
            for t in range(0, a.shape[1], stride):
                self.scalar(f"rollout/{key}_mean", mean[t], t)
                self.scalar(f"rollout/{key}_{'min' if key == 'clearance' else 'max'}", worst[t], t)
        if self.pictures:
            from tric.viz.plots import rollout_curves_figure

            self.figure("pictures/rollout_curves", rollout_curves_figure(curves, names), "rollout_curves.png")

    # ----------------------------------------------------------------- pictures beside the run
    def start_cost_pictures(self, method, parts) -> None:
        """Start drawing a learned cost's feature pictures (Figs. 9-10; :func:`cost_pictures`) beside what the run does
        next (:class:`tric.runs.background.Background`); :meth:`log_run` writes them. Methods without feature
        scores have none, nor a logger without pictures."""
        cost = getattr(method, "cost", None)
        if self.pictures and cost is not None and hasattr(cost, "scores") and "cost" not in self._pending:
            self._pending["cost"] = Background(functools.partial(cost_pictures, cost, parts["pre"]),
                                               "the feature pictures")

    def start_grasp_pictures(self, robot, ro, scenes, rows, name: str) -> None:
        """Start drawing the final grasps' picture and glTF scene (:func:`grasp_pictures`) of an evaluation beside
        what the run does next; :meth:`log_run` or :meth:`log_evaluation` writes them. ``rows``: the results'
        per-scene rows (their ``name``, ``grasp_error`` and ``success``); a second call does nothing, nor a call
        on a logger without pictures."""
        if not self.pictures or "grasps" in self._pending:
            return
        job = functools.partial(grasp_pictures, robot, ro.q[:, -1].clone(), list(scenes), [r["name"] for r in rows],
                                [r["grasp_error"] for r in rows], [r["success"] for r in rows], name)
        self._pending["grasps"] = Background(job, "the grasp pictures")

    def grasp_pictures_hook(self, robot, scenes, name: str):
        """An evaluator's ``on_labels(ro, sb, rows)`` (:func:`tric.runs.evaluate_job.evaluate_method`) that starts
        the grasp pictures (:meth:`start_grasp_pictures`) as soon as the labels are known, beside the rest of the
        scoring, the rollout file and the curves."""
        return lambda ro, sb, rows: self.start_grasp_pictures(robot, ro, scenes, rows, name)

    def _grasps(self, robot, ro, scenes, results, name: str):
        """The grasp pictures, started here unless :meth:`start_grasp_pictures` was called, written."""
        self.start_grasp_pictures(robot, ro, scenes, results["scenes"], name)
        if "grasps" in self._pending:
            pics, glb = self._pending.pop("grasps").result()
            self.add_pictures(pics)
            from tric.core.fileio import atomic_write

            atomic_write(self.out / f"grasps_{name}.glb", lambda tmp: Path(tmp).write_bytes(glb))

    def log_run(self, cfg, method, parts, results, ro, sb, robot, scenes) -> None:
        """Everything after training: weights, feature figures, grasps, eval metrics, hparams (the pictures that
        :meth:`start_cost_pictures` and :meth:`start_grasp_pictures` started, or drawn now)."""
        metrics = self._eval_scalars(results)
        cost = getattr(method, "cost", None)  # a learned cost (TRIC): its weights and feature scores
        if cost is not None and hasattr(cost, "scores"):
            if self.writer is not None:
                for pname, p in cost.named_parameters():
                    self.writer.add_histogram(f"weights/{pname}", p.detach().cpu(), 0)
            if self.pictures:
                self.start_cost_pictures(method, parts)
                pics, features = self._pending.pop("cost").result()
                self.add_pictures(pics)
            else:
                features = feature_numbers(cost.scores().detach().cpu(), parts["pre"].names)
            results.setdefault("features", {}).update(features)
        self._grasps(robot, ro, scenes, results, parts["method"])
        self.hparams(cfg, parts["method"], metrics)

    def hparams(self, cfg, method_name: str, metrics: dict) -> None:
        """The HParams entry of this run (in the run itself, no extra ``hparams`` run)."""
        if self.writer is None:
            return
        from torch.utils.tensorboard.summary import hparams

        exp, ssi, sei = hparams(hparam_dict(cfg, method_name), metrics)
        fw = self.writer._get_file_writer()
        for summ in (exp, ssi, sei):
            fw.add_summary(summ)

    def log_evaluation(self, method, results, ro, sb, robot, scenes, cfg=None) -> None:
        metrics = self._eval_scalars(results)
        self._grasps(robot, ro, scenes, results, method.name)
        if cfg is not None:
            self.hparams(cfg, method.name, metrics)

    def close(self) -> None:
        """Write ``log.json`` and close the event files; pictures started and never written are dropped (a run
        that failed after starting them: their child processes are stopped)."""
        cancel_unread(self._pending.values())
        self._pending.clear()
        write_json({"scalars": self.scalars}, self.out / "log.json")
        if self.writer is not None:
            self.writer.close()


class _NullWriter:
    def add_scalar(self, *a, **k):
        pass


@dataclasses.dataclass(frozen=True)
class Picture:
    """A drawn figure: its PNG bytes (:func:`tric.viz.render.figure_png`), and where :meth:`RunLogger.add_pictures`
    puts them: the event file's image ``tag`` at ``step`` and, when named, ``<run>/<png_name>``."""

    tag: str
    png: bytes
    height: int
    width: int
    png_name: str | None = None
    step: int = 0


def picture(tag: str, fig, png_name: str | None = None, step: int = 0) -> Picture:
    """Draw and encode ``fig`` once (:func:`tric.viz.render.figure_png`), then close it."""
    import matplotlib.pyplot as plt

    from tric.viz.render import figure_png

    try:
        png, height, width = figure_png(fig)
    finally:
        plt.close(fig)
    return Picture(tag, png, height, width, png_name, step)


def cost_pictures(cost, pre) -> tuple[list, dict]:
    """A learned cost's feature scores (Fig. 9) and landmark-pair maps (Fig. 10) as :class:`Picture` s, and the
    numbers ``results.json`` keeps of them (:func:`feature_numbers`)."""
    from tric.viz.plots import feature_scores_figure, landmark_pair_maps_figure, landmarks_of

    scores = cost.scores().detach().cpu()
    names = pre.names
    pics = [picture("pictures/feature_scores", feature_scores_figure(scores, names), "feature_scores.png"),
            picture("pictures/feature_pair_maps", landmark_pair_maps_figure(scores, names, landmarks_of(pre.raw_names)),
                    "feature_pair_maps.png")]
    return pics, feature_numbers(scores, names)


def feature_numbers(scores: torch.Tensor, names) -> dict:
    """What ``results.json``'s ``features`` keeps of a learned cost's feature scores: ``active_95`` (how many
    features hold 95 % of the score, :func:`tric.methods.tric.fit.active_features`) and the ``top`` 20 features
    with their scores."""
    from tric.methods.tric.fit import active_features

    order = scores.argsort(descending=True)[:20].tolist()
    return {"active_95": int(active_features(scores).to(torch.int64).sum()),
            "top": [[names[i], float(scores[i])] for i in order]}


def grasp_pictures(robot, q_final, scenes, titles, errors, success, name: str) -> tuple[list, bytes]:
    """The final grasps of the first :data:`GRASP_PANELS` scenes (each marked success or failure) as a
    :class:`Picture` (``pictures/<name>_grasps``, ``grasps_<name>.png``), and every scene's final posture as a
    binary glTF scene (:func:`tric.viz.render.grasp_scene`)."""
    from tric.viz.render import glb_bytes, grasp_figure, grasp_scene

    n = min(GRASP_PANELS, len(titles))
    fig = grasp_figure(robot, q_final[:n], list(scenes)[:n], titles=list(titles[:n]), errors=list(errors[:n]),
                       success=list(success[:n]))
    return [picture(f"pictures/{name}_grasps", fig, f"grasps_{name}.png")], glb_bytes(grasp_scene(robot, q_final,
                                                                                                  list(scenes)))


def hparam_dict(cfg, method_name: str) -> dict:
    """The run's HParams: ``method`` and every :data:`HPARAMS` key the config has (scalars only).

    ``cfg``: the composed config or its plain dict. A ``model.*`` key is left out for a method
    that does not read it (its registered keys, :mod:`tric.methods.registry`).
    """
    from omegaconf import DictConfig, OmegaConf

    from tric.methods import registry

    try:
        model_keys = registry.get(str(method_name)).keys
    except KeyError:
        model_keys = frozenset()
    hp = {"method": str(method_name)}
    for col, key in HPARAMS.items():
        if key.startswith("model.") and key.split(".", 1)[1] not in model_keys:
            continue  # e.g. K is TRIC's; a DPL run has none
        if isinstance(cfg, DictConfig):
            v = OmegaConf.select(cfg, key, default=None)
        else:
            v = cfg
            for part in key.split("."):
                v = v.get(part) if isinstance(v, dict) else None
        if v is None:
            continue
        if isinstance(v, (bool, int, float, str)):
            hp[col] = v if not isinstance(v, str) else v.rsplit("/", 1)[-1]
    return hp


def rollout_curves(method, ro, sb, world, every: int = 1) -> dict:
    """Per-cycle curves of a rollout, each ``(B, T+1)`` numpy float64.

    ``f``: the learned cost f(phi(q)) (methods with ``value``, i.e. TRIC; absent otherwise);
    ``target_distance``: the mean over the fingertips (the description's tips) of their signed distance to the
    target surface (m); ``clearance``: the rollout's smallest signed distance (m).
    """
    q = ro.q[:, ::every]
    B, T1, n = q.shape
    flat = q.reshape(-1, n).to(torch.float64)
    tips = world.robot.description.tips
    poses = world.robot.link_poses(flat, tips)[..., :3, 3]  # (B*T1, k, 3)
    sdf, _ = world.target_sdf(sb.to(dtype=torch.float64))(poses.reshape(B, T1 * len(tips), 3))
    out = {"target_distance": sdf.reshape(B, T1, len(tips)).mean(-1).detach().cpu().double().numpy(),
           "clearance": ro.min_clearance[:, ::every].detach().cpu().double().numpy()}
    if hasattr(method, "value"):
        obj = sb.target_pose.to(torch.float64).repeat_interleave(T1, 0)
        out = {"f": method.value(flat, obj).reshape(B, T1).detach().cpu().double().numpy(), **out}
    return out


def read_log(path) -> dict:
    """Read a run's ``log.json``."""
    return json.loads(Path(path).read_text())
