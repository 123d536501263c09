"""The paper's plots: feature scores (Fig. 9), landmark-pair score maps (Fig. 10) and metric
curves (Figs. 5, 6 and 7).

Every function returns a :class:`matplotlib.figure.Figure` drawn on an Agg canvas (no pyplot
state, works headless) and saves a PNG when given ``path``.

Feature names are those of :class:`tric.core.features.TaskFeatures`: ``"c:a@b"`` with ``c`` in
``x, y, z, n`` (a coordinate of landmark a's origin in landmark b's frame, or the norm) and
a, b landmark names (``object``, then the robot description's fingertips, lower digits and palm
centre).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tric.core.features import COORDS


def landmarks_of(names) -> tuple:
    """The landmark order of feature names: every landmark in order of first appearance (the
    features' own order, :class:`tric.core.features.TaskFeatures`: the object first, then the
    robot's landmarks)."""
    out: list = ["object"]
    for name in names:
        if str(name).startswith("q:"):
            continue
        _, a, b = parse_feature_name(str(name))
        for lm in (b, a):
            if lm not in out:
                out.append(lm)
    return tuple(out)


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path, dpi: int) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi)


def _scores_array(scores, names) -> tuple[np.ndarray, list[str]]:
    try:
        import torch

        if isinstance(scores, torch.Tensor):
            scores = scores.detach().cpu().double().numpy()
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    names = [str(n) for n in names]
    if len(names) != len(s):
        raise ValueError(f"{len(s)} scores for {len(names)} names")
    if not np.all(np.isfinite(s)):
        raise ValueError("scores contain NaN or inf")
    if np.any(s < 0):
        raise ValueError("scores must be non-negative")
    return s, names


def mass_count(scores, mass: float = 0.95) -> int:
    """Number of features whose scores carry a fraction ``mass`` of the total (the rule of
    :func:`tric.methods.tric.fit.active_features`: the fewest largest scores, 0 if all are 0).

    Parameters
    ----------
    scores : (D,) array or tensor
    mass : float in (0, 1]

    Returns
    -------
    int
    """
    if not 0.0 < mass <= 1.0:
        raise ValueError(f"mass must be in (0, 1], got {mass}")
    s = np.sort(np.asarray(scores, dtype=np.float64).reshape(-1))[::-1]
    total = s.sum()
    if not total > 0:
        return 0
    cum = np.cumsum(s)
    return int(min(np.searchsorted(cum, mass * total * (1.0 - 1e-12)) + 1, len(s)))


# ---------------------------------------------------------------------------------- Fig. 9
def feature_scores_figure(scores, names, top: int | None = 15, mass: float = 0.95, yscale: str = "auto",
                          title: str | None = None, path=None, dpi: int = 100):
    """Fig. 9: the features sorted by their score s(y) (Sec. 4.3).

    Left: every feature's score against its rank, the ones carrying ``mass`` of the score
    total in colour, the rest grey, with a dashed line at the cut. Right: the ``top`` highest
    scores as horizontal bars labelled with the feature names.

    Parameters
    ----------
    scores : (D,) array or tensor
        Non-negative scores (:meth:`tric.methods.tric.cost.Cost.scores`).
    names : sequence of str
        (D,) feature names.
    top : int or None
        How many names to show (``None`` or 0: no name panel).
    mass : float
        Share of the score total the coloured features carry (title count).
    yscale : {"auto", "log", "linear"}
        ``"auto"``: log when the positive scores span more than two decades.
    title : str, optional
        Default: ``"Feature scores s(y): k of D features carry 95% of the score"``.
    path : str or Path, optional
        Save a PNG there.

    Returns
    -------
    matplotlib.figure.Figure
    """
    s, names = _scores_array(scores, names)
    D = len(s)
    if D == 0:
        raise ValueError("no features")
    order = np.argsort(-s, kind="stable")
    ss = s[order]
    k = mass_count(s, mass)
    pos = ss[ss > 0]
    if yscale == "auto":
        yscale = "log" if len(pos) > 1 and pos.max() / pos.min() > 100.0 else "linear"
    if yscale not in ("log", "linear"):
        raise ValueError(f"yscale must be 'auto', 'log' or 'linear', got {yscale!r}")
    ntop = min(int(top or 0), D)
    fig = _figure(11.0 if ntop else 7.0, 4.2)
    if ntop:
        gs = fig.add_gridspec(1, 2, width_ratios=(1.6, 1.0), left=0.07, right=0.98, bottom=0.13, top=0.88,
                              wspace=0.55)
        ax = fig.add_subplot(gs[0])
        axt = fig.add_subplot(gs[1])
    else:
        ax = fig.add_subplot(1, 1, 1)
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.88)
    rank = np.arange(1, D + 1)
    colors = np.where(rank <= k, "C0", "0.7")
    if yscale == "log":
        floor = pos.min() * 0.5 if len(pos) else 1.0
        ax.bar(rank, np.where(ss > 0, ss, np.nan), width=1.0, color=colors, linewidth=0, bottom=0)
        ax.set_yscale("log")
        ax.set_ylim(floor, ss.max() * 2.0 if ss.max() > 0 else 1.0)
    else:
        ax.bar(rank, ss, width=1.0, color=colors, linewidth=0)
        ax.set_ylim(0.0, ss.max() * 1.05 if ss.max() > 0 else 1.0)
    if 0 < k < D:
        ax.axvline(k + 0.5, color="C3", ls="--", lw=1.0, label=f"{k} features: {100 * mass:.0f}% of the score")
        ax.legend(loc="upper right", fontsize=8, frameon=False)
    ax.set_xlim(0.5, D + 0.5)
    ax.set_xlabel("feature rank")
    ax.set_ylabel("score s(y)")
    ax.spines[["top", "right"]].set_visible(False)
    if ntop:
        y = np.arange(ntop)
        axt.barh(y, ss[:ntop], color=np.where(np.arange(1, ntop + 1) <= k, "C0", "0.7"), height=0.75)
        axt.set_yticks(y, [names[i] for i in order[:ntop]], fontsize=8, family="monospace")
        axt.invert_yaxis()
        axt.set_xlabel("score s(y)")
        axt.set_title(f"top {ntop}", fontsize=9)
        axt.spines[["top", "right"]].set_visible(False)
        axt.tick_params(axis="y", length=0)
    fig.suptitle(title if title is not None else
                 f"Feature scores s(y): {k} of {D} features carry {100 * mass:.0f}% of the score", fontsize=11)
    _save(fig, path, dpi)
    return fig


# ---------------------------------------------------------------------------------- Fig. 10
def parse_feature_name(name: str) -> tuple[str, str, str]:
    """``"c:a@b"`` -> ``(c, a, b)``; raises ValueError for anything else."""
    try:
        c, rest = name.split(":", 1)
        a, b = rest.split("@", 1)
    except ValueError:
        raise ValueError(f"feature name {name!r} is not of the form 'c:a@b'") from None
    if c not in COORDS or not a or not b:
        raise ValueError(f"feature name {name!r}: coordinate must be one of {COORDS} and both landmarks named")
    return c, a, b


def landmark_pair_maps(scores, names, landmarks: Sequence[str] | None = None) -> np.ndarray:
    """The scores arranged as the four landmark-pair maps of Fig. 10.

    Parameters
    ----------
    scores : (D,) array or tensor
    names : sequence of str
        (D,) names ``"c:a@b"``; any subset of the 224 (pruned features are simply absent); joint
        angles ``"q:<joint>"`` (``features.joints``) have no pair and are left out of the maps.
    landmarks : sequence of str or None
        The L landmarks, in row/column order (``None``: :func:`landmarks_of` the names; pass
        ``("object",) + robot.landmarks`` for a pruned subset).

    Returns
    -------
    (4, L, L) ndarray
        ``maps[c, b, a]`` = score of ``"c:a@b"`` for c in (x, y, z, n): rows b (the reference
        frame), columns a; NaN where no such feature was given and on the diagonal.
    """
    s, names = _scores_array(scores, names)
    if landmarks is None:
        landmarks = landmarks_of(names)
    idx = {n: i for i, n in enumerate(landmarks)}
    L = len(landmarks)
    maps = np.full((len(COORDS), L, L), np.nan)
    seen = set()
    for name, v in zip(names, s):
        if name.startswith("q:"):  # features.joints: no landmark pair
            continue
        c, a, b = parse_feature_name(name)
        for lm in (a, b):
            if lm not in idx:
                raise ValueError(f"feature name {name!r}: unknown landmark {lm!r} (known: {list(landmarks)})")
        if a == b:
            raise ValueError(f"feature name {name!r}: a landmark against itself")
        if name in seen:
            raise ValueError(f"feature name {name!r} appears twice")
        seen.add(name)
        maps[COORDS.index(c), idx[b], idx[a]] = v
    return maps


def landmark_pair_maps_figure(scores, names, landmarks: Sequence[str] | None = None, log: bool = False,
                              cmap: str = "viridis", title: str | None = None, path=None, dpi: int = 100):
    """Fig. 10: the feature scores as four landmark-pair maps (x, y, z and the norm n).

    Cell (row b, column a) of map c holds the score of feature ``"c:a@b"`` (landmark a's
    origin in landmark b's frame). Features absent from ``names`` (pruned away) are hatched;
    the diagonal is blank. One colour bar for the four maps.

    Parameters
    ----------
    scores : (D,) array or tensor
    names : sequence of str
        (D,) feature names.
    landmarks : sequence of str
        Row/column order (default: :func:`landmarks_of` the names).
    log : bool
        Logarithmic colour scale (zero scores then show as the lowest colour).
    cmap : str
    title : str, optional
    path : str or Path, optional
        Save a PNG there.

    Returns
    -------
    matplotlib.figure.Figure
        ``fig.axes[c].images[0].get_array()`` is map c of :func:`landmark_pair_maps` (masked
        where NaN).
    """
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Rectangle

    if landmarks is None:
        landmarks = landmarks_of(names)
    maps = landmark_pair_maps(scores, names, landmarks)
    L = len(landmarks)
    vals = maps[np.isfinite(maps)]
    vmax = float(vals.max()) if vals.size and vals.max() > 0 else 1.0
    if log:
        pos = vals[vals > 0]
        vmin = float(pos.min()) if pos.size else vmax * 1e-3
        if vmin >= vmax:
            vmin = vmax / 10.0
        norm = LogNorm(vmin=vmin, vmax=vmax, clip=True)
    else:
        norm = Normalize(vmin=0.0, vmax=vmax)
    import matplotlib

    cm = matplotlib.colormaps[cmap].with_extremes(bad=(1, 1, 1, 0))
    fig = _figure(15.0, 4.6)
    gs = fig.add_gridspec(1, 5, width_ratios=(1, 1, 1, 1, 0.06), left=0.075, right=0.955, bottom=0.24, top=0.86,
                          wspace=0.12)
    im = None
    for c, coord in enumerate(COORDS):
        ax = fig.add_subplot(gs[c])
        m = maps[c]
        if log:
            m = np.where(m > 0, m, np.where(np.isfinite(m), norm.vmin, np.nan))
        ax.add_patch(Rectangle((-0.5, -0.5), L, L, facecolor="white", edgecolor="0.75", hatch="////",
                               linewidth=0, zorder=0))
        im = ax.imshow(np.ma.masked_invalid(m), cmap=cm, norm=norm, interpolation="nearest", zorder=1,
                       extent=(-0.5, L - 0.5, L - 0.5, -0.5))
        for i in range(L):
            ax.add_patch(Rectangle((i - 0.5, i - 0.5), 1, 1, facecolor="white", edgecolor="none", zorder=2))
        ax.set_xticks(range(L), landmarks, rotation=60, ha="right", rotation_mode="anchor", fontsize=8)
        ax.set_yticks(range(L), landmarks if c == 0 else [""] * L, fontsize=8)
        ax.set_xticks(np.arange(L + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(L + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", linewidth=0.8)
        ax.tick_params(which="minor", length=0)
        ax.set_title(f"{coord}" if coord != "n" else "n = |x|", fontsize=11)
        ax.set_xlabel("landmark a")
        if c == 0:
            ax.set_ylabel("landmark b (frame)")
        ax.set_xlim(-0.5, L - 0.5)
        ax.set_ylim(L - 0.5, -0.5)
    cax = fig.add_subplot(gs[4])
    fig.colorbar(im, cax=cax, label="score s(y)")
    n_given = int(np.isfinite(maps).sum())
    fig.suptitle(title if title is not None else
                 f"Feature scores by landmark pair (feature c:a@b, {n_given} kept; hatched: pruned)", fontsize=11)
    _save(fig, path, dpi)
    return fig


# ---------------------------------------------------------------------------------- Figs. 5-7
def metric_vs_parameter_figure(table: Sequence[Mapping], x: str, y: str = "grasp_error_mean",
                               yerr: str | None = "grasp_error_std", series: str | None = "method",
                               hlines: Mapping[str, float] | None = None, x_order: Sequence | None = None,
                               xscale: str = "linear", xlabel: str | None = None, ylabel: str | None = None,
                               title: str | None = None, ylim=None, dodge: float | None = None, path=None,
                               dpi: int = 100, yerr_label: str | None = None, legend_outside: bool = True):
    """A metric against a parameter, one line with error bars per series (Figs. 5, 6, 7).

    Parameters
    ----------
    table : sequence of mapping
        Rows, e.g. ``{"method": "TRIC K=30", "M": 60, "grasp_error_mean": 0.12,
        "grasp_error_std": 0.02}``. Rows lacking ``x`` or ``y`` are skipped.
    x : str
        Key of the parameter (numbers, or strings such as ``"(a)"``: then categorical, in
        ``x_order`` or in order of first appearance).
    y : str
        Key of the plotted value.
    yerr : str or None
        Key of the error bar half-length (e.g. a standard deviation over training seeds); rows
        without it get no bar.
    series : str or None
        Key whose value names each line (``None``: one line).
    hlines : mapping of str to float, optional
        Labelled horizontal reference lines, e.g. ``{"teacher": 0.07, "success threshold": 0.25}``.
    x_order : sequence, optional
        Category order for a categorical ``x``.
    xscale : {"linear", "log"}
    xlabel, ylabel, title : str, optional
    ylim : (float, float), optional
        Default: from 0 when every value is non-negative, else automatic.
    dodge : float, optional
        Horizontal offset between series (in x units; default 0.06 for categorical x, 0 else).
    path : str or Path, optional
        Save a PNG there (and a PDF beside it for a ``.png`` path).
    yerr_label : str, optional
        What the error bars are (e.g. ``"std over seeds"``): the legend's title says so.
    legend_outside : bool
        The legend right of the axes, off the data (default); else inside, where matplotlib finds room.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows = [r for r in table if r.get(x) is not None and r.get(y) is not None]
    if not rows:
        raise ValueError(f"no rows with both {x!r} and {y!r}")
    categorical = any(isinstance(r[x], str) for r in rows)
    if categorical:
        cats = list(x_order) if x_order is not None else list(dict.fromkeys(str(r[x]) for r in rows))
        missing = {str(r[x]) for r in rows} - set(map(str, cats))
        if missing:
            raise ValueError(f"x values {sorted(missing)} are not in x_order {list(cats)}")
        pos = {str(c): i for i, c in enumerate(cats)}

        def xv(r):
            return float(pos[str(r[x])])
    else:
        def xv(r):
            return float(r[x])
    groups: dict = {}
    for r in rows:
        groups.setdefault(r.get(series) if series is not None else None, []).append(r)
    n = len(groups)
    if dodge is None:
        dodge = 0.06 if categorical else 0.0
    fig = _figure(8.4 if legend_outside else 6.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    fig.subplots_adjust(left=0.1 if legend_outside else 0.13, right=0.66 if legend_outside else 0.97, bottom=0.13,
                        top=0.9)
    markers = "osD^vP*X"
    for i, (name, rs) in enumerate(groups.items()):
        rs = sorted(rs, key=xv)
        xs = np.array([xv(r) for r in rs]) + (i - (n - 1) / 2.0) * dodge
        ys = np.array([float(r[y]) for r in rs])
        es = np.array([float(r[yerr]) if yerr is not None and r.get(yerr) is not None else np.nan for r in rs])
        label = None if name is None else str(name)
        ax.errorbar(xs, ys, yerr=None if np.all(np.isnan(es)) else np.nan_to_num(es), marker=markers[i % len(markers)],
                    ms=5, capsize=3, lw=1.4, label=label, color=f"C{i % 10}")
    for j, (label, val) in enumerate((hlines or {}).items()):
        ax.axhline(float(val), color=("0.35", "C3", "0.6", "C7")[j % 4], ls=("--", ":", "-.", (0, (5, 1)))[j % 4],
                   lw=1.1, label=str(label))
    if categorical:
        ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        ax.set_xlim(-0.5, len(cats) - 0.5)
    else:
        ax.set_xscale(xscale)
        xs_all = sorted({xv(r) for r in rows})
        if len(xs_all) <= 8:
            ax.set_xticks(xs_all, [f"{v:g}" for v in xs_all])
            ax.minorticks_off()
        if xscale == "log" and len(xs_all) > 1:
            ax.set_xlim(xs_all[0] / 1.25, xs_all[-1] * 1.25)
    if ylim is not None:
        ax.set_ylim(*ylim)
    elif all(float(r[y]) >= 0 for r in rows) and all(float(v) >= 0 for v in (hlines or {}).values()):
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel(xlabel or x)
    ax.set_ylabel(ylabel or y.replace("_", " "))
    if title:
        ax.set_title(title, fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.spines[["top", "right"]].set_visible(False)
    if ax.get_legend_handles_labels()[1]:
        title = f"error bars: {yerr_label}" if yerr_label else None
        if legend_outside:
            ax.legend(fontsize=8, frameon=False, loc="center left", bbox_to_anchor=(1.02, 0.5), title=title,
                      title_fontsize=8)
        else:
            ax.legend(fontsize=8, frameon=False, loc="best", title=title, title_fontsize=8)
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
        if str(path).endswith(".png"):
            fig.savefig(str(path)[:-4] + ".pdf", bbox_inches="tight")
    return fig


# ---------------------------------------------------------------------------------- rollouts
CURVE_LABELS = {"f": "learned cost f(phi(q))", "target_distance": "fingertip distance to target (m)",
                "clearance": "clearance (m)"}


def rollout_curves_figure(curves: Mapping, names: Sequence[str], path=None, dpi: int = 100):
    """Per-control-cycle curves of an evaluation rollout, one panel per quantity, one line per scene.

    Parameters
    ----------
    curves : mapping of str to (B, T+1) array
        :func:`tric.runs.tblog.rollout_curves` (``f``, ``target_distance``, ``clearance``).
    names : sequence of str
        (B,) scene names (legend, outside the panels).
    path : str or Path, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    keys = [k for k in ("f", "target_distance", "clearance") if k in curves]
    if not keys:
        raise ValueError("no curves to draw")
    fig = _figure(4.2 * len(keys) + 1.8, 3.6)
    B = np.asarray(curves[keys[0]]).shape[0]
    right = 1.0 - 1.8 / (4.2 * len(keys) + 1.8)
    fig.subplots_adjust(left=0.06, right=right - 0.01, bottom=0.15, top=0.86, wspace=0.3)
    lines = []
    for j, k in enumerate(keys):
        ax = fig.add_subplot(1, len(keys), j + 1)
        a = np.asarray(curves[k], dtype=np.float64)
        for b in range(B):
            (ln,) = ax.plot(np.arange(a.shape[1]), a[b], lw=0.9, color=f"C{b % 10}",
                            ls=("-", "--", ":")[(b // 10) % 3])
            if j == 0:
                lines.append(ln)
        if k == "clearance":
            ax.axhline(0.0, color="C3", lw=0.8, ls="--")
        ax.set_xlabel("control cycle")
        ax.set_title(CURVE_LABELS.get(k, k), fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.spines[["top", "right"]].set_visible(False)
    fig.legend(lines, [str(n) for n in names], loc="center left", bbox_to_anchor=(right, 0.5), fontsize=7,
               frameon=False, title="scene", title_fontsize=8)
    fig.suptitle("Evaluation rollouts, per control cycle", fontsize=11)
    _save(fig, path, dpi)
    return fig
