"""Pictures: robot renderings (tric.viz.render) and the paper's plots (tric.viz.plots).

Each figure is saved as a PNG and read back: its size must be sane and its content more than
one colour. Geometric content is checked against independent numbers: the robot's world
triangles against yourdfpy's link poses, the landmark-pair maps against the documented
224-feature layout, the plotted curves against the table rows.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from tric.viz import plots

from tric.viz import render as viz
from tric.core.features import COORDS, TaskFeatures
from tric.core.scenes import Scene, Shape, batch
from tric.methods.teacher.controller import home_posture

SPHERE_CENTRE = (0.5, 0.0, 0.3)

from tric.core.description import default_description  # noqa: E402

LANDMARKS = ("object",) + default_description().landmarks


def _png_stats(path):
    """Read a PNG back: (file size in bytes, (H, W, 3) float RGB in [0, 1])."""
    import matplotlib.image as mpimg

    img = mpimg.imread(str(path))[..., :3]
    return path.stat().st_size, img


def _check_png(path, min_bytes=5_000, max_bytes=1_000_000, min_std=0.05):
    size, img = _png_stats(path)
    assert min_bytes < size < max_bytes, f"{path.name}: {size} bytes"
    assert img.std() > min_std, f"{path.name}: nearly one colour (std {img.std():.4f})"
    colours = np.unique((img.reshape(-1, 3) * 255).astype(np.uint8), axis=0)
    assert len(colours) > 50, f"{path.name}: only {len(colours)} colours"
    return img


@pytest.fixture(scope="module")
def sphere_scene():
    return Scene("sphere", Shape.sphere(0.05, SPHERE_CENTRE))


# ---------------------------------------------------------------------------------- geometry
def test_robot_triangles_follow_yourdfpy_link_poses(robot, yourdfpy_model, yourdfpy_poses, random_q):
    """Every primitive's mesh sits where yourdfpy puts its link: box corners at the box's
    corners, cylinder vertices on the rim circles of radius r at +-length/2 along the axis."""
    q = random_q(robot, 3, 7)
    tri, normal, color = viz.robot_triangles(robot, q)
    prims = robot.collision_primitives
    counts = [12 if p.shape == "box" else 4 * viz.CYLINDER_SECTIONS if p.shape == "cylinder" else 320 for p in prims]
    assert tri.shape == (3, sum(counts), 3, 3) and normal.shape == (3, sum(counts), 3)
    assert color.shape == (sum(counts), 3)
    links = sorted({p.link for p in prims})
    T = yourdfpy_poses(yourdfpy_model, robot.joint_names, q.numpy(), links)  # (3, L, 4, 4)
    start = 0
    for p, n in zip(prims, counts):
        W = T[:, links.index(p.link)] @ p.origin  # (3, 4, 4) world pose of the primitive
        local = np.einsum("kji,kvj->kvi", W[:, :3, :3], tri[:, start:start + n].reshape(3, -1, 3) - W[:, None, :3, 3])
        if p.shape == "box":
            np.testing.assert_allclose(np.abs(local), np.broadcast_to(0.5 * np.array(p.size), local.shape), atol=1e-9)
        elif p.shape == "cylinder":
            r, length = p.size
            rho = np.linalg.norm(local[..., :2], axis=-1)
            rim = rho > 1e-9  # cap centres are on the axis
            np.testing.assert_allclose(rho[rim], r, atol=1e-9)
            np.testing.assert_allclose(np.abs(local[..., 2]), 0.5 * length, atol=1e-9)
        nrm = normal[:, start:start + n]
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=-1), 1.0, atol=1e-9)
        # outward: each face normal points away from the primitive's centre
        centre_to_face = tri[:, start:start + n].mean(2) - W[:, None, :3, 3]
        assert ((centre_to_face * nrm).sum(-1) > 0).all()
        start += n


def test_occluded_by_a_square():
    """Two triangles covering the unit square at z = 1 hide points below it from a camera above."""
    sq = np.array([[[0, 0, 1], [1, 0, 1], [1, 1, 1]], [[0, 0, 1], [1, 1, 1], [0, 1, 1]]], dtype=float)
    pts = np.array([[0.5, 0.5, 0.0], [0.2, 0.7, 0.5], [0.5, 0.5, 2.0], [1.5, 0.5, 0.0], [0.5, 0.5, 1.0]])
    hidden = viz.occluded(pts, np.array([0.0, 0.0, 1.0]), sq)
    # below (twice), above, beside, on the surface (within eps: not hidden)
    np.testing.assert_array_equal(hidden, [True, True, False, False, False])
    # looking from below, the points under the square are visible and the one above is hidden
    np.testing.assert_array_equal(viz.occluded(pts, np.array([0.0, 0.0, -1.0]), sq),
                                  [False, False, True, False, False])


def test_table_tiles_cover_the_rectangle():
    """Quads on the 0.1 m grid, cut at the rectangle's edges, tile it exactly at z = 0."""
    for xlim, ylim in (((-0.2, 0.75), (-0.45, 0.4)), ((0.375, 0.625), (-0.125, 0.125))):
        q = viz._table_tiles(xlim, ylim)
        lo, hi = q.min(1), q.max(1)
        area = ((hi[:, 0] - lo[:, 0]) * (hi[:, 1] - lo[:, 1])).sum()
        assert area == pytest.approx((xlim[1] - xlim[0]) * (ylim[1] - ylim[0]), abs=1e-12)
        assert (q[..., 2] == 0).all() and (hi[:, :2] - lo[:, :2] <= viz.TABLE_TILE + 1e-12).all()
        np.testing.assert_allclose(q[..., :2].reshape(-1, 2).min(0), (xlim[0], ylim[0]))
        np.testing.assert_allclose(q[..., :2].reshape(-1, 2).max(0), (xlim[1], ylim[1]))


# ---------------------------------------------------------------------------------- renderings
def test_render_scene_home_posture(robot, sphere_scene, tmp_path):
    """The home posture and a sphere: both views render, the close-up is centred on the red target."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3))
    FigureCanvasAgg(fig)
    q = home_posture()
    axes = []
    for i, view in enumerate(viz.VIEWS):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        viz.render_scene(ax, robot, q, sphere_scene, view=view, landmarks=True, title=view)
        axes.append(ax)
    # close-up limits: the 0.25 m cube around the target
    for lim, c in zip((axes[1].get_xlim(), axes[1].get_ylim(), axes[1].get_zlim()), SPHERE_CENTRE):
        np.testing.assert_allclose(lim, (c - 0.125, c + 0.125), atol=1e-12)
    # overview limits contain the table corner at the base and the flange height
    assert axes[0].get_xlim()[0] <= 0.0 and axes[0].get_zlim()[0] <= 0.0 <= axes[0].get_zlim()[1]
    path = tmp_path / "home.png"
    fig.savefig(path, dpi=100)
    img = _check_png(path, min_bytes=3_000)
    H, W, _ = img.shape
    assert (H, W) == (300, 600)
    # the red pixels of each panel are centred where the axes project the target centre
    from mpl_toolkits.mplot3d import proj3d

    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    red = (r > 0.2) & (g < 0.3 * r) & (b < 0.3 * r)  # shaded red, dark side included
    for ax, (c0, c1), min_px in ((axes[0], (0, W // 2), 50), (axes[1], (W // 2, W), 1500)):
        rows, cols = np.nonzero(red[:, c0:c1])
        assert len(rows) > min_px
        px, py, _ = proj3d.proj_transform(*SPHERE_CENTRE, ax.get_proj())
        dx, dy = ax.transData.transform((px, py))
        np.testing.assert_allclose([cols.mean() + c0, rows.mean()], [dx, H - dy], atol=3.0)


def test_grasp_figure_15_scenes(robot, tmp_path):
    """15 scenes (a SceneBatch, with an obstacle): one PNG under 1 MB in a few seconds."""
    rng = np.random.default_rng(3)
    scenes = []
    for i in range(15):
        c = (0.45 + 0.1 * rng.random(), -0.2 + 0.4 * rng.random(), 0.2 + 0.2 * rng.random())
        obs = (Shape.box((0.14, 0.3, 0.02), (c[0], c[1], c[2] + 0.2)),) if i % 5 == 0 else ()
        scenes.append(Scene(f"s{i}", Shape.sphere(0.05, c), obs))
    qs = home_posture().expand(15, -1)
    path = tmp_path / "grid.png"
    t0 = time.perf_counter()
    fig = viz.grasp_figure(robot, qs, batch(scenes), errors=np.linspace(0, 1, 15), path=path)
    elapsed = time.perf_counter() - t0
    assert elapsed < 30.0, f"15 scenes took {elapsed:.1f} s"
    _check_png(path)
    assert len(fig.axes) == 30
    titles = [sf._suptitle.get_text() for sf in fig.subfigs if sf._suptitle is not None]
    assert titles[0] == "s0  e = 0.000" and titles[-1] == "s14  e = 1.000"


def test_grasp_scene_glb_round_trip(robot, yourdfpy_model, yourdfpy_poses, random_q, tmp_path):
    """The .glb of final grasps, read back with trimesh: one node per primitive, target, obstacle
    and table of every scene; each scene shifted by its grid cell; every robot primitive where
    yourdfpy puts its link (vertex centroid = the primitive's origin, all shapes are symmetric)."""
    import trimesh

    scenes = [Scene("a", Shape.sphere(0.05, SPHERE_CENTRE)),
              Scene("b", Shape.cylinder(0.05, 0.3, (0.55, -0.1, 0.25), (0.0, 0.6, 0.0)),
                    (Shape.box((0.06, 0.06, 0.06), (0.4, 0.0, 0.5)),))]
    q = random_q(robot, 2, 11)
    viz.save_glb(viz.grasp_scene(robot, q, scenes, spacing=1.5, ncols=2), tmp_path / "g.glb")
    back = trimesh.load(tmp_path / "g.glb")
    names = set(back.graph.nodes_geometry)
    prims = robot.collision_primitives
    assert len(names) == 2 * len(prims) + 2 + 1 + 2
    assert {"a/target", "a/table", "b/target", "b/obstacle_0", "b/table"} <= names

    def centroid(name):
        T, geom = back.graph[name]
        return trimesh.transformations.transform_points(back.geometry[geom].vertices, T).mean(0)

    np.testing.assert_allclose(centroid("a/target"), SPHERE_CENTRE, atol=1e-6)
    np.testing.assert_allclose(centroid("b/target"), (0.55 + 1.5, -0.1, 0.25), atol=1e-6)
    np.testing.assert_allclose(centroid("b/obstacle_0"), (0.4 + 1.5, 0.0, 0.5), atol=1e-6)
    links = sorted({p.link for p in prims})
    T = yourdfpy_poses(yourdfpy_model, robot.joint_names, q.numpy(), links)
    count: dict = {}
    for p in prims:
        i = count[p.link] = count.get(p.link, -1) + 1
        for k, (name, dx) in enumerate((("a", 0.0), ("b", 1.5))):
            want = (T[k, links.index(p.link)] @ p.origin)[:3, 3] + (dx, 0.0, 0.0)
            np.testing.assert_allclose(centroid(f"{name}/{p.link}_{i}"), want, atol=1e-5)
    with pytest.raises(ValueError, match="postures"):
        viz.grasp_scene(robot, q[:1], scenes)


def test_grasp_figure_rejects_mismatched_input(robot, sphere_scene):
    with pytest.raises(ValueError, match="2 postures for 1 scenes"):
        viz.grasp_figure(robot, home_posture().expand(2, -1), [sphere_scene])
    with pytest.raises(ValueError, match="views"):
        viz.grasp_figure(robot, home_posture()[None], [sphere_scene], views=("top",))


def test_trajectory_figure_draws_palm_path(robot, sphere_scene, tmp_path):
    """Ghosts along a straight joint-space motion and the palm-centre path of every posture."""
    q0, q1 = home_posture(), home_posture().clone()
    q1[1] += 0.4
    q1[3] -= 0.3
    s = torch.linspace(0, 1, 11, dtype=torch.float64)[:, None]
    traj = (1 - s) * q0 + s * q1
    path = tmp_path / "traj.png"
    fig = viz.trajectory_figure(robot, traj, sphere_scene, every=3, path=path)
    _check_png(path)
    palm = robot.link_poses(traj, ["palm_center"])[:, 0, :3, 3].numpy()
    line = fig.axes[0].get_lines()[0]
    np.testing.assert_allclose(np.stack(line.get_data_3d(), -1), palm, atol=1e-12)
    # opaque final posture + ghosts at 0, 3, 6, 9
    n_faces = viz.robot_triangles(robot, q0)[0].shape[1]
    (coll,) = [c for c in fig.axes[0].collections if c.get_zorder() == 1]  # robot and objects
    n_ghost = int(np.isclose(coll.get_facecolor()[:, 3], 0.22).sum())
    # about half of each ghost's faces look at the camera
    assert 4 * n_faces // 4 < n_ghost < 4 * 3 * n_faces // 4


def test_figure_to_image_shape(robot, sphere_scene):
    fig = viz.grasp_figure(robot, home_posture()[None], [sphere_scene], panel_size=2.0, dpi=100)
    img = viz.figure_to_image(fig)
    w, h = fig.get_size_inches() * fig.dpi
    assert img.dtype == np.uint8 and img.shape == (round(h), round(w), 3)
    assert img.std() > 10


def test_figure_to_image_png_is_what_savefig_writes(robot, sphere_scene, tmp_path):
    """One drawing serves a PNG and a TensorBoard image array (``add_image``; a run's pictures use figure_png, the
    same encoding): the PNG has savefig's bytes at the figure's dpi, and the returned image is the PNG's pixels."""
    import matplotlib.image as mimage

    def fig():
        return viz.grasp_figure(robot, home_posture()[None], [sphere_scene], panel_size=2.0, dpi=100)

    fig().savefig(tmp_path / "savefig.png", dpi=100)
    img = viz.figure_to_image(fig(), tmp_path / "once.png")
    assert (tmp_path / "once.png").read_bytes() == (tmp_path / "savefig.png").read_bytes()
    png = mimage.imread(tmp_path / "once.png")  # float RGBA in [0, 1]
    assert np.array_equal(np.round(png[..., :3] * 255).astype(np.uint8), img)


# ---------------------------------------------------------------------------------- plots
@pytest.fixture(scope="module")
def feature_names(robot):
    return TaskFeatures(robot).names


def test_pair_maps_follow_the_feature_layout(feature_names):
    """maps[c, b, a] holds the score of 'c:a@b'; with all 224 features, map c's off-diagonal
    cells in row-major order are block c of the documented layout (index c * 56 + k)."""
    D = len(feature_names)
    scores = np.arange(1.0, D + 1.0)
    maps = plots.landmark_pair_maps(scores, feature_names)
    L = len(LANDMARKS)
    assert maps.shape == (4, L, L)
    off = ~np.eye(L, dtype=bool)
    for c in range(4):
        np.testing.assert_array_equal(maps[c][off], scores[c * 56:(c + 1) * 56])
        assert np.isnan(np.diag(maps[c])).all()
    # one known cell: y of tip_2 in the palm frame
    lm = list(LANDMARKS)
    i = feature_names.index("y:tip_2@palm_center")
    assert maps[COORDS.index("y"), lm.index("palm_center"), lm.index("tip_2")] == scores[i]


def test_pair_maps_figure_pruned_cells_blank(feature_names, tmp_path):
    rng = np.random.default_rng(11)
    keep = np.sort(rng.choice(len(feature_names), 100, replace=False))
    names = [feature_names[i] for i in keep]
    scores = rng.random(100)
    names[0], scores[0] = "z:object@tip_3", 7.5
    if names.count("z:object@tip_3") > 1:  # drawn twice: drop the other one
        j = names.index("z:object@tip_3", 1)
        del names[j]
        scores = np.delete(scores, j)
    path = tmp_path / "maps.png"
    fig = plots.landmark_pair_maps_figure(scores, names, LANDMARKS, path=path)
    _check_png(path)
    lm = list(LANDMARKS)
    arr = fig.axes[COORDS.index("z")].images[0].get_array()
    assert arr[lm.index("tip_3"), lm.index("object")] == 7.5
    maps = plots.landmark_pair_maps(scores, names, LANDMARKS)
    for c in range(4):
        a = fig.axes[c].images[0].get_array()
        np.testing.assert_array_equal(np.ma.getmaskarray(a), np.isnan(maps[c]))
        np.testing.assert_array_equal(a.compressed(), maps[c][~np.isnan(maps[c])])
    assert int((~np.isnan(maps)).sum()) == len(names)
    # the shared colour bar spans the largest score
    assert fig.axes[-1].get_ylim()[1] == pytest.approx(7.5)


def test_pair_maps_reject_bad_names():
    with pytest.raises(ValueError, match="form"):
        plots.landmark_pair_maps([1.0], ["x-tip_1-object"])
    with pytest.raises(ValueError, match="unknown landmark"):
        plots.landmark_pair_maps([1.0], ["x:tip_9@object"], LANDMARKS)
    with pytest.raises(ValueError, match="twice"):
        plots.landmark_pair_maps([1.0, 2.0], ["x:tip_1@object", "x:tip_1@object"])
    with pytest.raises(ValueError, match="2 scores for 1 names"):
        plots.landmark_pair_maps([1.0, 2.0], ["x:tip_1@object"])


def test_mass_count_matches_training_rule():
    from tric.methods.tric.fit import active_features

    rng = np.random.default_rng(5)
    for trial in range(20):
        s = rng.random(100) ** (1 + 10 * rng.random())
        s[rng.random(100) < 0.2] = 0.0
        for mass in (0.5, 0.9, 0.95, 1.0):
            assert plots.mass_count(s, mass) == int(active_features(torch.tensor(s), mass=mass).sum())
    assert plots.mass_count(np.zeros(5)) == 0
    # hand count: 6 + 3 = 9 of 10 is 90%
    assert plots.mass_count([6.0, 3.0, 1.0], 0.9) == 2


def test_feature_scores_figure(feature_names, tmp_path):
    rng = np.random.default_rng(2)
    names = feature_names[:100]
    scores = np.exp(-9 * rng.random(100))
    path = tmp_path / "fig9.png"
    fig = plots.feature_scores_figure(scores, names, top=15, path=path)
    _check_png(path)
    k = plots.mass_count(scores, 0.95)
    assert f"{k} of 100 features carry 95%" in fig._suptitle.get_text()
    top_axes = fig.axes[1]
    labels = [t.get_text() for t in top_axes.get_yticklabels()]
    assert labels == [names[i] for i in np.argsort(-scores)[:15]]
    bars = sorted(fig.axes[0].patches, key=lambda p: p.get_x())
    np.testing.assert_allclose([p.get_height() for p in bars], np.sort(scores)[::-1])
    assert fig.axes[0].get_yscale() == "log"  # scores span almost four decades
    lin = plots.feature_scores_figure(np.linspace(1, 2, 100), names, top=None)
    assert lin.axes[0].get_yscale() == "linear" and len(lin.axes) == 1


def test_metric_vs_parameter_figure(tmp_path):
    rows = [{"method": m, "M": M, "grasp_error_mean": e, "grasp_error_std": 0.1 * e}
            for m, base in (("TRIC", 0.1), ("DPL", 0.3)) for M, e in ((40, base), (10, 2 * base), (20, 1.5 * base))]
    rows.append({"method": "TRIC", "M": 60})  # no metric: skipped
    path = tmp_path / "fig5.png"
    fig = plots.metric_vs_parameter_figure(rows, "M", hlines={"teacher": 0.07, "success threshold": 0.25}, path=path)
    _check_png(path, min_bytes=3_000)
    ax = fig.axes[0]
    conts = ax.containers
    assert [c.get_label() for c in conts] == ["TRIC", "DPL"]
    x, y = conts[0].lines[0].get_data()
    np.testing.assert_allclose(x, [10, 20, 40])
    np.testing.assert_allclose(y, [0.2, 0.15, 0.1])
    hl = [ln for ln in ax.get_lines() if ln.get_label() in ("teacher", "success threshold")]
    assert sorted(ln.get_ydata()[0] for ln in hl) == [0.07, 0.25]
    # categorical x (Fig. 7), in a given order
    rows7 = [{"method": m, "set": s, "grasp_error_mean": v} for m in ("TRIC", "DPL")
             for s, v in (("(c)", 0.3), ("(a)", 0.1), ("(b)", 0.2))]
    fig7 = plots.metric_vs_parameter_figure(rows7, "set", yerr=None, x_order=["(a)", "(b)", "(c)"],
                                            path=tmp_path / "fig7.png")
    _check_png(tmp_path / "fig7.png", min_bytes=3_000)
    ax7 = fig7.axes[0]
    assert [t.get_text() for t in ax7.get_xticklabels()] == ["(a)", "(b)", "(c)"]
    x, y = ax7.containers[0].lines[0].get_data()
    np.testing.assert_allclose(x, np.arange(3) - 0.03)  # dodged left of the category
    np.testing.assert_allclose(y, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="not in x_order"):
        plots.metric_vs_parameter_figure(rows7, "set", x_order=["(a)", "(b)"])
    with pytest.raises(ValueError, match="no rows"):
        plots.metric_vs_parameter_figure(rows7, "M")
