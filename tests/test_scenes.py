"""Scenes: built-in sets, scene files, geometric checks and the padded batch layout."""

import itertools
import math

import numpy as np
import pytest
import torch
import trimesh
import yaml
from omegaconf import OmegaConf
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation
from scipy.stats import kstest

from tric.core import scenes as S
from tric.core.scenes import (BOX, CYLINDER, PAD, SPHERE, Scene, SceneError, Shape, batch, grid_subset, load_scene_file,
                         load_scene_set, save_scene_file, shapes_overlap)

LOW = np.array([0.35, -0.25, 0.15])
HIGH = np.array([0.75, 0.25, 0.55])
SIZES = {"grid": 27, "validation": 15, "perturbed_0": 30, "perturbed_2": 30, "perturbed_4": 30,
         "cylinder_train": 10, "cylinder_test": 10, "obstacle": 10, "clutter": 10,
         # issue 11: development sets (training targets + box), second layouts, final sets
         "grid_obstacle": 27, "grid_obstacle_large": 27, "obstacle_large": 10, "cylinder_shifted": 10,
         "validation_final": 15, "cylinder_final": 10, "cylinder_final_2": 10, "obstacle_final": 10,
         "panda_grid": 27, "panda_validation": 15, "panda_final": 15,  # issue 13: the Panda's training, validation and final sets
         "clutter_dev": 10, "clutter_final": 10,  # issue 16: the planner's development and final sets
         # session 15: cylinder training-set designs and their development sets (not defaults)
         "cylinder_dev": 20, "cylinder_dev_offplane": 20, "cylinder_train_grid": 10, "cylinder_train_uniform": 10,
         "cylinder_train_offplane": 10, "cylinder_final_3": 10,
         "cylinder_final_4": 10,  # session 16
         "cylinder_final_5": 10}  # session 18
TRAINING = ("grid", "cylinder_train")


@pytest.fixture(scope="module")
def sets():
    return {name: load_scene_set(name) for name in SIZES}


def positions(scenes):
    return np.array([s.target.position for s in scenes])


def set_cfg(name):
    return yaml.safe_load((S.SCENE_CONF_DIR / f"{name}.yaml").read_text())


def trimesh_of(shape: Shape, sections=512):
    if shape.shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=shape.size[0])
    elif shape.shape == "box":
        mesh = trimesh.creation.box(extents=shape.size[:3])
    else:
        mesh = trimesh.creation.cylinder(radius=shape.size[0], height=shape.size[1], sections=sections)
    mesh.apply_transform(shape.pose)
    return mesh


# ------------------------------------------------------------------------------ poses
def test_rpy_matrix_matches_scipy_fixed_axes_xyz():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-math.pi, math.pi, (50, 3)):
        np.testing.assert_allclose(S.rpy_matrix(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-14)
    s = Shape.box((0.1, 0.2, 0.3), (0.1, -0.2, 0.3), (0.3, -0.4, 1.2))
    np.testing.assert_allclose(s.pose[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(s.pose[3], [0, 0, 0, 1])


def test_shape_rejects_inconsistent_size_rows():
    with pytest.raises(ValueError):
        Shape("sphere", (0.05, 0.1, 0.0), (0, 0, 1))
    with pytest.raises(ValueError):
        Shape("cone", (0.05, 0.0, 0.0), (0, 0, 1))
    with pytest.raises(ValueError):
        Shape.cylinder(0.05, -0.3, (0, 0, 1))
    with pytest.raises(ValueError):
        Shape.sphere(0.05, (0, float("nan"), 1))


# ------------------------------------------------------------------------------ built-in sets
def test_builtin_set_sizes_names_and_reproducible(sets):
    assert set(SIZES) | {"file"} == set(S.available_scene_sets())
    for name, scenes in sets.items():
        assert len(scenes) == SIZES[name], name
        assert len({s.name for s in scenes}) == len(scenes)
        assert load_scene_set(name) == scenes  # same config, same scenes
        # from the config mapping (as Hydra passes cfg.scene) the same scenes come out
        assert load_scene_set(OmegaConf.create(set_cfg(name))) == scenes


def test_seeds_differ_between_sets_and_change_the_draw():
    seeds = {name: set_cfg(name).get("seed") for name in SIZES}
    assert seeds["grid"] is None
    assert seeds["perturbed_0"] == seeds["perturbed_2"] == seeds["perturbed_4"]
    families = [seeds[n] for n in ("validation", "perturbed_0", "cylinder_train", "cylinder_test", "obstacle")]
    assert len(set(families)) == len(families)
    cfg = set_cfg("validation")
    other = load_scene_set({**cfg, "seed": cfg["seed"] + 1})
    assert np.abs(positions(other) - positions(load_scene_set(cfg))).min() > 1e-6


def test_draws_follow_the_documented_recipe():
    cfg = set_cfg("validation")
    expected = LOW + (HIGH - LOW) * np.random.default_rng(cfg["seed"]).random((15, 3))
    np.testing.assert_array_equal(positions(load_scene_set("validation")), expected)
    # PCG64's bit stream is frozen by NumPy; this value changes only if the set changes
    np.testing.assert_allclose(expected[0], [0.5950379714279803, -0.24214976608983424, 0.22507583075277188],
                               rtol=0, atol=1e-15)


def test_grid_points_radius_and_names(sets):
    grid = sets["grid"]
    axes = [np.linspace(LOW[d], HIGH[d], 3) for d in range(3)]
    for (i, j, k), s in zip(itertools.product(range(3), repeat=3), grid):
        assert s.name == f"grid_{i}{j}{k}"
        np.testing.assert_allclose(s.target.position, [axes[0][i], axes[1][j], axes[2][k]], atol=1e-15)
        assert s.target.shape == "sphere" and s.target.size == (0.05, 0.0, 0.0) and s.obstacles == ()
    np.testing.assert_allclose(positions(grid).min(0), LOW)
    np.testing.assert_allclose(positions(grid).max(0), HIGH)


def test_grid_subsets_cover_the_box_and_nest(sets):
    grid = sets["grid"]
    ijk = {s.name: tuple(int(c) for c in s.name[-3:]) for s in grid}
    n3, n9, n27 = (grid_subset(grid, n) for n in (3, 9, 27))
    assert n27 == grid
    assert [ijk[s.name] for s in n3] == [(0, 0, 0), (1, 1, 1), (2, 2, 2)]
    idx9 = [ijk[s.name] for s in n9]
    assert len(set(idx9)) == 9
    for a, b in itertools.combinations(range(3), 2):  # every pair of axes: all 9 value pairs once
        assert len({(t[a], t[b]) for t in idx9}) == 9
    assert set(n3) <= set(n9)
    with pytest.raises(ValueError, match="N = 3, 9 or 27"):
        grid_subset(grid, 5)
    with pytest.raises(ValueError, match="27 grid scenes"):
        grid_subset(grid[:9], 3)


def test_validation_inside_box_and_off_the_grid(sets):
    p = positions(sets["validation"])
    assert np.all(p >= LOW) and np.all(p <= HIGH)
    dist = np.linalg.norm(p[:, None] - positions(sets["grid"])[None], axis=-1)
    assert dist.min() > 1e-3
    assert all(not s.obstacles for s in sets["validation"])


def test_perturbed_sets_share_grid_points_and_scale_offsets(sets):
    grid = {s.target.position for s in sets["grid"]}
    p0, p2, p4 = (positions(sets[f"perturbed_{k}"]) for k in (0, 2, 4))
    assert all(tuple(p) in grid for p in p0)  # sigma = 0: exactly grid points
    assert len({tuple(p) for p in p0}) > 10  # drawn with replacement from all 27
    d2, d4 = p2 - p0, p4 - p0
    np.testing.assert_allclose(d4, 2 * d2, atol=1e-12)  # common random numbers
    assert 0.015 < d2.std() < 0.025 and abs(d2.mean()) < 0.008  # 90 draws of N(0, 0.02^2)


def test_normal_draws_are_standard_normal():
    z = S._normal(np.random.default_rng(3), (20000,))
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1) < 0.02
    assert kstest(z, "norm").pvalue > 1e-3


def test_cylinders_rotate_about_y_and_stay_above_table(sets):
    train, test = sets["cylinder_train"], sets["cylinder_test"]
    angles = {}
    for name, scenes in (("train", train), ("test", test)):
        a = np.array([s.target.rpy[1] for s in scenes])
        assert np.all((a >= 0) & (a <= math.pi / 2))
        for s in scenes:
            t = s.target
            assert t.shape == "cylinder" and t.size == (0.05, 0.30, 0.0) and t.rpy[0] == t.rpy[2] == 0.0
            ang = t.rpy[1]
            np.testing.assert_allclose(t.rotation[:, 2], [math.sin(ang), 0, math.cos(ang)], atol=1e-15)
            np.testing.assert_allclose(t.position, [0.55, 0.0, 0.30])
        angles[name] = a
    assert np.abs(angles["train"][:, None] - angles["test"][None]).min() > 1e-3  # other rotations
    # lowest point: closed form against a fine mesh, for the sets and a sweep over [0, pi/2]
    sweep = [Shape.cylinder(0.05, 0.30, (0.55, 0, 0.30), (0, a, 0)) for a in np.linspace(0, math.pi / 2, 91)]
    for c in [s.target for s in train + test] + sweep:
        mesh_low = trimesh_of(c).vertices[:, 2].min()
        assert mesh_low - 1e-5 <= c.lowest_z() <= mesh_low + 1e-12
    lowest = min(c.lowest_z() for c in sweep)
    assert lowest == pytest.approx(0.30 - math.hypot(0.15, 0.05), abs=1e-4) and lowest > 0.14


def test_cylinder_draws_grid_and_strata():
    """``draw: stratified`` (``cylinder_train``) puts the uniform draw of the same seed
    (``cylinder_train_uniform``) into its ``count`` strata; ``draw: grid`` spans [low, high] evenly with
    both ends; an unknown draw is refused by name."""
    angle = lambda scenes: np.array([s.target.rpy[1] for s in scenes])  # noqa: E731
    cfg = set_cfg("cylinder_train_uniform")
    assert {k: v for k, v in set_cfg("cylinder_train").items() if k not in ("name", "draw")} == \
        {k: v for k, v in cfg.items() if k != "name"} and set_cfg("cylinder_train")["draw"] == "stratified"
    u = np.random.default_rng(cfg["seed"]).random(10)
    np.testing.assert_array_equal(angle(load_scene_set(cfg)), (math.pi / 2) * u)
    strata = angle(load_scene_set("cylinder_train"))
    np.testing.assert_allclose(strata, (math.pi / 2) * (np.arange(10) + u) / 10, rtol=0, atol=1e-15)
    assert np.all((strata >= (math.pi / 20) * np.arange(10)) & (strata < (math.pi / 20) * np.arange(1, 11)))
    grid = angle(load_scene_set("cylinder_train_grid"))
    np.testing.assert_allclose(grid, np.linspace(0, math.pi / 2, 10), rtol=0, atol=1e-15)
    assert grid[0] == 0.0 and grid[-1] == pytest.approx(math.pi / 2, abs=1e-15)
    assert "seed" not in set_cfg("cylinder_train_grid")  # a grid needs no seed (unless it draws an offset)
    with pytest.raises(SceneError, match="draw"):
        load_scene_set({**cfg, "draw": "sobol"})
    with pytest.raises(SceneError, match="seed"):
        load_scene_set({**set_cfg("cylinder_train_grid"), "offset": {"low": 0.05, "high": 0.1}})
    off = load_scene_set("cylinder_train_offplane")  # the uniform draw moved off the mirror plane, nothing else
    np.testing.assert_array_equal(angle(off), angle(load_scene_set(cfg)))
    assert {s.target.position for s in off} == {(0.55, 0.10, 0.30)}


def test_lowest_point_of_boxes_matches_vertices():
    rng = np.random.default_rng(1)
    for _ in range(30):
        b = Shape.box(rng.uniform(0.02, 0.3, 3), rng.uniform(0, 1, 3), rng.uniform(-math.pi, math.pi, 3))
        assert b.lowest_z() == pytest.approx(trimesh_of(b).vertices[:, 2].min(), abs=1e-12)


def test_targets_are_roughly_reachable(sets):
    from tric.core.robot import Robot

    robot = Robot.load()
    T = robot.link_poses(torch.zeros(1, 14, dtype=torch.float64), ["arm_2_link", "arm_5_link"])[0, :, :3, 3].numpy()
    shoulder, upper_reach = T[0], np.linalg.norm(T[1] - T[0]) + 0.2  # shoulder-to-wrist + ~0.2 m hand
    np.testing.assert_allclose(shoulder, [0, 0, 0.25], atol=1e-12)
    for name, scenes in sets.items():
        p = positions(scenes)
        assert np.linalg.norm(p - shoulder, axis=1).max() < upper_reach, name
        assert np.all(p[:, 0] > 0.25), name  # in front of the robot (perturbed sets leave the box)


# ------------------------------------------------------------------------------ obstacle set
def test_obstacle_lies_in_the_direct_approach(sets):
    """B's centre is ``fraction`` of the way from the target to the hand's start, ``side`` across;
    the straight path of the palm centre passes within a hand's radius (5 cm) of B."""
    import yaml

    cfg = yaml.safe_load((S.SCENE_CONF_DIR / "obstacle.yaml").read_text())["obstacle"]
    start = np.asarray(cfg["approach_from"])
    for s in sets["obstacle"]:
        (box,) = s.obstacles
        t = np.asarray(s.target.position)
        assert box.shape == "box" and box.size == tuple(cfg["size"])
        d = start - t
        lateral = np.cross(d, [0, 0, 1]) / np.linalg.norm(np.cross(d, [0, 0, 1]))
        np.testing.assert_allclose(box.position, t + cfg["fraction"] * d + cfg["side"] * lateral, atol=1e-12)
        mesh = trimesh_of(box)
        line = t + np.linspace(0, 1, 400)[:, None] * d
        _, dist, _ = trimesh.proximity.closest_point(mesh, line)
        assert dist.min() < 0.05, s.name
        assert not shapes_overlap(box, s.target) and box.lowest_z() > 0
    for name in ("grid", "validation", "perturbed_0", "perturbed_2", "perturbed_4", "cylinder_train", "cylinder_test"):
        assert all(not s.obstacles for s in sets[name])


# ------------------------------------------------------------------------------ overlap tests
def _random_shape(rng, kind):
    pos, rpy = rng.uniform(-0.25, 0.25, 3), rng.uniform(-math.pi, math.pi, 3)
    if kind == "sphere":
        return Shape.sphere(rng.uniform(0.03, 0.15), pos)
    if kind == "box":
        return Shape.box(rng.uniform(0.05, 0.35, 3), pos, rpy)
    return Shape.cylinder(rng.uniform(0.03, 0.12), rng.uniform(0.1, 0.4), pos, rpy)


def test_sphere_overlaps_are_exact_against_meshes():
    rng = np.random.default_rng(2)
    seen = {True: 0, False: 0}
    for kind in ("sphere", "box", "cylinder"):
        for _ in range(40):
            sph, other = _random_shape(rng, "sphere"), _random_shape(rng, kind)
            # signed distance of the sphere centre to the other's surface (> 0 inside)
            sd = trimesh.proximity.signed_distance(trimesh_of(other, sections=256), [sph.position])[0]
            gap = -sd - sph.size[0]  # surface-to-surface distance, < 0 when they interpenetrate
            if abs(gap) < 1e-3:  # mesh approximation of round surfaces: leave near-touching out
                continue
            assert shapes_overlap(sph, other) == (gap < 0), (kind, gap)
            assert shapes_overlap(other, sph) == (gap < 0)
            seen[gap < 0] += 1
    assert min(seen.values()) > 15


def test_sphere_touching_a_rotated_box_corner():
    box = Shape.box((0.2, 0.1, 0.3), (0.5, 0.0, 0.4), (0.3, -0.2, 0.9))
    corner = box.pose @ np.array([0.1, 0.05, 0.15, 1.0])
    outward = box.rotation @ (np.array([1.0, 1.0, 1.0]) / math.sqrt(3))  # inside the corner's normal cone
    for r, expected in ((0.05 - 1e-6, False), (0.05 + 1e-6, True)):
        sph = Shape.sphere(r, corner[:3] + 0.05 * outward)
        assert shapes_overlap(sph, box) == expected


def _common_depth(a: Shape, b: Shape) -> float:
    """Largest t such that some point lies at least t inside every face of both boxes (a linear
    programme): > 0 when the boxes interpenetrate, < 0 when they are apart."""
    rows, rhs = [], []
    for box in (a, b):
        R, c, h = box.rotation, np.asarray(box.position), box.half_extents()
        for i in range(3):
            for sign in (1.0, -1.0):  # sign * R_i . (x - c) + t <= h_i
                rows.append(np.append(sign * R[:, i], 1.0))
                rhs.append(h[i] + sign * R[:, i] @ c)
    res = linprog([0, 0, 0, -1], A_ub=np.array(rows), b_ub=np.array(rhs), bounds=[(None, None)] * 3 + [(None, 1)])
    assert res.status == 0
    return -res.fun


def test_box_box_separating_axes_against_linear_programme():
    rng = np.random.default_rng(4)
    seen = {True: 0, False: 0}
    for _ in range(200):
        a, b = _random_shape(rng, "box"), _random_shape(rng, "box")
        depth = _common_depth(a, b)
        if abs(depth) < 1e-6:
            continue
        assert shapes_overlap(a, b) == (depth > 0), depth
        seen[depth > 0] += 1
    assert min(seen.values()) > 30
    # face to face, 45 degrees about z: corner of B touches the face of A at x = 0.1
    a = Shape.box((0.2, 0.2, 0.2), (0, 0, 0.5))
    for dx, expected in ((1e-6, False), (-1e-6, True)):
        b = Shape.box((0.2, 0.2, 0.2), (0.1 + 0.1 * math.sqrt(2) + dx, 0, 0.5), (0, 0, math.pi / 4))
        assert shapes_overlap(a, b) == expected


def test_cylinder_overlap_is_conservative():
    rng = np.random.default_rng(5)
    for kind in ("box", "cylinder"):
        for _ in range(40):
            c, other = _random_shape(rng, "cylinder"), _random_shape(rng, kind)
            pts = trimesh.sample.volume_mesh(trimesh_of(c, 64), 4000)
            if trimesh_of(other, 64).contains(pts).any():  # a common point: must be reported
                assert shapes_overlap(c, other) and shapes_overlap(other, c)
    # a box near the round edge of an upright cylinder, inside its bounding box only: refused
    cyl = Shape.cylinder(0.05, 0.3, (0.5, 0.0, 0.3))
    box = Shape.box((0.02, 0.02, 0.1), (0.5 + 0.05, 0.05, 0.3), (0, 0, math.pi / 4))
    assert _common_depth(Shape.box((0.1, 0.1, 0.3), (0.5, 0, 0.3)), box) > 0.004  # inside the bounding box
    mesh = trimesh_of(box)
    pts = np.concatenate([mesh.vertices, trimesh.sample.volume_mesh(mesh, 2000)])
    assert np.hypot(pts[:, 0] - 0.5, pts[:, 1]).min() > 0.055  # apart from the round surface
    assert shapes_overlap(cyl, box)


# ------------------------------------------------------------------------------ scene files
def test_file_round_trip(tmp_path, sets):
    scenes = sets["obstacle"][:3] + sets["cylinder_test"][:2] + sets["grid"][:2] + [
        Scene("box_target", Shape.box((0.06, 0.08, 0.2), (0.5, 0.1, 0.2), (0.1, 0.2, 0.3)), (
            Shape.cylinder(0.02, 0.3, (0.6, -0.2, 0.2), (math.pi / 2, 0, 0.4)),
            Shape.sphere(0.04, (0.4, 0.2, 0.5)))),
    ]
    path = tmp_path / "scenes.yaml"
    save_scene_file(scenes, path)
    assert load_scene_file(path) == scenes
    raw = yaml.safe_load(path.read_text())["scenes"]
    assert set(raw[-1]["target"]) == {"shape", "size", "position", "rpy"}
    assert set(raw[-1]["obstacles"][0]) == {"shape", "radius", "length", "position", "rpy"}
    assert set(raw[5]["target"]) == {"shape", "radius", "position", "rpy"} and "obstacles" not in raw[5]
    # through the `file` scene set, as `scene=file scene.path=PATH` gives it
    cfg = OmegaConf.merge(OmegaConf.load(S.SCENE_CONF_DIR / "file.yaml"), {"path": str(path)})
    assert load_scene_set(cfg) == scenes
    with pytest.raises(SceneError, match=r"scene set 'file': path: missing"):
        load_scene_set(OmegaConf.load(S.SCENE_CONF_DIR / "file.yaml"))


def test_docstring_example_file(tmp_path):
    text = S.__doc__.split("::\n", 1)[1].split("\nEvery object", 1)[0]
    path = tmp_path / "example.yaml"
    path.write_text(text)
    s0, s1 = load_scene_file(path)
    assert s0.name == "s0" and s0.target == Shape.sphere(0.05, (0.5, 0.0, 0.3))
    assert s0.obstacles == (Shape.box((0.1, 0.3, 0.02), (0.5, 0.0, 0.45)),)
    assert s1.target == Shape.cylinder(0.05, 0.3, (0.55, 0.0, 0.3), (0, 0.7, 0)) and s1.obstacles == ()


GOOD = "{shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}"
BAD_CASES = {
    "unknown shape": ("{shape: cone, radius: 0.05, position: [0.5, 0, 0.3]}", None, "target.shape: unknown shape 'cone'"),
    "missing field": ("{shape: sphere, position: [0.5, 0, 0.3]}", None, "target.radius: missing"),
    "missing position": ("{shape: box, size: [0.1, 0.1, 0.1]}", None, "target.position: missing"),
    "missing shape": ("{radius: 0.05, position: [0.5, 0, 0.3]}", None, "target.shape: missing"),
    "unknown field": ("{shape: sphere, radius: 0.05, colour: red, position: [0.5, 0, 0.3]}", None,
                      "target.colour: unknown field"),
    "size of another shape": ("{shape: sphere, radius: 0.05, length: 0.2, position: [0.5, 0, 0.3]}", None,
                              "target.length: unknown field"),
    "nan": ("{shape: sphere, radius: .nan, position: [0.5, 0, 0.3]}", None, "target.radius: non-finite"),
    "inf": ("{shape: sphere, radius: 0.05, position: [0.5, .inf, 0.3]}", None, "target.position[1]: non-finite"),
    "string number": ("{shape: sphere, radius: 'big', position: [0.5, 0, 0.3]}", None, "target.radius: expected a number"),
    "short vector": ("{shape: box, size: [0.1, 0.1], position: [0.5, 0, 0.3]}", None, "target.size: expected a list of 3"),
    "zero size": ("{shape: cylinder, radius: 0.05, length: 0, position: [0.5, 0, 0.3]}", None,
                  "target.length: must be > 0"),
    "sphere under table": ("{shape: sphere, radius: 0.05, position: [0.5, 0, 0.03]}", None,
                           "target: lowest point at z = -0.02"),
    "tilted box under table": (GOOD, "[{shape: box, size: [0.3, 0.1, 0.02], position: [0.2, 0.3, 0.1], rpy: [0, 1.0, 0]}]",
                               "obstacles[0]: lowest point"),
    "lying cylinder under table": ("{shape: cylinder, radius: 0.05, length: 0.3, position: [0.5, 0, 0.04], "
                                   "rpy: [0, 1.5707963, 0]}", None, "target: lowest point"),
    "overlap": (GOOD, "[{shape: box, size: [0.1, 0.1, 0.1], position: [0.5, 0.5, 0.5]}, "
                      "{shape: box, size: [0.1, 0.3, 0.02], position: [0.5, 0.0, 0.355]}]", "obstacles[1]: overlaps the target"),
    "obstacle unknown field": (GOOD, "[{shape: box, size: [0.1, 0.1, 0.1], position: [0.5, 0.5, 0.5], pose: 1}]",
                               "obstacles[0].pose: unknown field"),
    "obstacles not a list": (GOOD, "{shape: box}", "obstacles: expected a list"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_file_names_file_scene_and_field(tmp_path, case):
    target, obstacles, expected = BAD_CASES[case]
    bad = f"  - name: s3\n    target: {target}\n" + (f"    obstacles: {obstacles}\n" if obstacles else "")
    path = tmp_path / "scenes.yaml"
    path.write_text(f"scenes:\n  - name: s0\n    target: {GOOD}\n{bad}  - name: s9\n    target: {GOOD}\n")
    with pytest.raises(SceneError) as info:
        load_scene_file(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: scene 's3': {expected}"), msg
    assert info.value.scene == "s3" and isinstance(info.value, ValueError)


@pytest.mark.parametrize("text, expected", [
    ("scenes: []\n", "scenes: expected a non-empty list"),
    ("items: []\n", "items: unknown field"),
    ("scenes: [\n", "not valid YAML"),
    (f"scenes:\n  - name: a\n    target: {GOOD}\n  - name: a\n    target: {GOOD}\n", "scene 'a': name: duplicate of scene #0"),
    (f"scenes:\n  - target: {GOOD}\n", "scene '#0': name: missing"),
    (f"scenes:\n  - name: a\n    target: {GOOD}\n    extra: 1\n", "scene 'a': extra: unknown field"),
])
def test_bad_file_structure(tmp_path, text, expected):
    path = tmp_path / "scenes.yaml"
    path.write_text(text)
    with pytest.raises(SceneError, match="^" + str(path).replace("\\", "\\\\") + ": "):
        load_scene_file(path)
    with pytest.raises(SceneError) as info:
        load_scene_file(path)
    assert expected in str(info.value)


def test_unreadable_file_and_bad_set_configs(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene_file(tmp_path / "absent.yaml")
    with pytest.raises(SceneError, match="no built-in scene set 'gird'"):
        load_scene_set("gird")
    cfg = set_cfg("perturbed_2")
    for change, expected in [({"sigmaa": 0.1}, "scene set 'perturbed_2': sigmaa: unknown field"),
                             ({"kind": "spiral"}, "kind: unknown kind 'spiral'"),
                             ({"seed": 1.5}, "seed: expected an integer"),
                             ({"sigma": -0.01}, "sigma: must be >= 0"),
                             ({"sigma": 0.5}, "target: lowest point"),
                             ({"box": {"low": [0, 0, 0], "high": [1, 1]}}, "box.high: expected a list of 3")]:
        with pytest.raises(SceneError) as info:
            load_scene_set({**cfg, **change})
        assert expected in str(info.value), (change, str(info.value))
    with pytest.raises(SceneError, match="scene set 'obstacle': obstacle.fraction: must be between 0 and 1"):
        load_scene_set({**set_cfg("obstacle"), "obstacle": {"size": [0.06, 0.06, 0.06], "approach_from": [0.2, 0, 0.7],
                                                             "fraction": 1.5, "side": 0.06}})
    with pytest.raises(SceneError, match="obstacles\\[0\\]: overlaps the target"):
        save_scene_file([Scene("x", Shape.sphere(0.05, (0.5, 0, 0.3)), (Shape.sphere(0.05, (0.5, 0, 0.35)),))],
                        tmp_path / "out.yaml")


# ------------------------------------------------------------------------------ batches
def test_batch_layout_and_padding(sets):
    extra = Scene("two", Shape.cylinder(0.05, 0.3, (0.55, 0, 0.3), (0, 0.5, 0)), (
        Shape.box((0.1, 0.3, 0.02), (0.5, 0.0, 0.6)), Shape.sphere(0.03, (0.3, 0.3, 0.3))))
    scenes = sets["grid"][:2] + sets["obstacle"][:2] + [extra]
    b = batch(scenes, dtype=torch.float32)
    assert (S.SPHERE, S.BOX, S.CYLINDER, S.PAD) == (0, 1, 2, -1)
    assert len(b) == 5 and b.n_obstacles == 2 and b.names == tuple(s.name for s in scenes)
    assert b.target_code.tolist() == [SPHERE, SPHERE, SPHERE, SPHERE, CYLINDER] and b.target_code.dtype == torch.int64
    assert b.target_pose.shape == (5, 4, 4) and b.target_pose.dtype == torch.float32
    assert b.target_size.shape == (5, 3) and b.obstacle_size.shape == (5, 2, 3) and b.obstacle_pose.shape == (5, 2, 4, 4)
    assert b.obstacle_valid.tolist() == [[False, False], [False, False], [True, False], [True, False], [True, True]]
    assert b.obstacle_code.tolist() == [[PAD, PAD], [PAD, PAD], [BOX, PAD], [BOX, PAD], [BOX, SPHERE]]
    pad = ~b.obstacle_valid
    assert torch.equal(b.obstacle_pose[pad], torch.eye(4).expand(int(pad.sum()), 4, 4))
    assert torch.all(b.obstacle_size[pad] == 0)
    np.testing.assert_allclose(b.target_size[4].numpy(), [0.05, 0.3, 0.0], rtol=1e-7)
    np.testing.assert_allclose(b.obstacle_size[4].numpy(), [[0.1, 0.3, 0.02], [0.03, 0, 0]], rtol=1e-7)
    b64 = batch(scenes)
    for k, s in enumerate(scenes):
        np.testing.assert_array_equal(b64.target_pose[k].numpy(), s.target.pose)
        for o, ob in enumerate(s.obstacles):
            np.testing.assert_array_equal(b64.obstacle_pose[k, o].numpy(), ob.pose)
    # padding to a fixed O, indexing and casting
    b4 = batch(scenes, n_obstacles=4)
    assert b4.obstacle_valid.shape == (5, 4) and torch.equal(b4.obstacle_valid[:, :2], b64.obstacle_valid)
    with pytest.raises(ValueError, match="below the largest"):
        batch(scenes, n_obstacles=1)
    sub = b64[[4, 0]]
    assert sub.names == ("two", "grid_000") and torch.equal(sub.obstacle_code[0], b64.obstacle_code[4])
    assert b64[2].target_pose.shape == (1, 4, 4) and len(b64[1:3]) == 2
    assert b64.to(dtype=torch.float32).target_pose.dtype == torch.float32
    assert b64.to(dtype=torch.float32).obstacle_code.dtype == torch.int64
    empty = batch(sets["grid"])
    assert empty.obstacle_pose.shape == (27, 0, 4, 4) and empty.obstacle_valid.shape == (27, 0)


def test_clutter_dev_is_built_from_training_targets(sets):
    """The planner's development set holds grid training targets only, none of the clutter test set's."""
    grid, dev, test = positions(sets["grid"]), positions(sets["clutter_dev"]), positions(sets["clutter"])
    assert all(np.isclose(grid, p).all(1).any() for p in dev)
    assert not any(np.isclose(test, p).all(1).any() for p in dev)
    assert len({tuple(p) for p in dev}) == len(dev)
    assert all(s.obstacles for s in sets["clutter_dev"])
