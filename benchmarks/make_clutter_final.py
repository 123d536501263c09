"""Draw the planner's final clutter set once: ``conf/scene/clutter_final.yaml``.

    python benchmarks/make_clutter_final.py [--seed 3003] [--out conf/scene/clutter_final.yaml]

Ten spheres (r = 5 cm) uniform in the inner part of the training box, each under a lid 12-20 cm
above its centre (turned up to 0.3 rad about the vertical), with walls drawn from {none, left,
right, both sides, back} and 0-2 boxes on the table at least 15 cm (horizontally) from the
target: the kinds of clutter of ``clutter`` and ``clutter_dev``, drawn by a rule instead of
written by hand. The set was drawn once with seed 3003 after every setting of the planner was
frozen, and scored once (``results/discussion/clutter.md``); it is not to be redrawn or edited.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import yaml

WALLS = ("none", "left", "right", "both", "back")
WALL_P = (0.3, 0.2, 0.2, 0.1, 0.2)


def _r(x) -> float:
    return round(float(x), 3)


def draw(seed: int, count: int = 10) -> list[dict]:
    rng = np.random.default_rng(seed)
    scenes = []
    for i in range(count):
        x, y, z = rng.uniform(0.4, 0.7), rng.uniform(-0.2, 0.2), rng.uniform(0.15, 0.45)
        lid_z = z + rng.uniform(0.12, 0.20)
        lx, ly = rng.uniform(0.22, 0.30), rng.uniform(0.24, 0.34)
        yaw = rng.uniform(-0.3, 0.3)
        obs = [{"shape": "box", "size": [_r(lx), _r(ly), 0.02], "position": [_r(x + 0.02), _r(y), _r(lid_z)],
                "rpy": [0.0, 0.0, _r(yaw)]}]
        walls = WALLS[rng.choice(len(WALLS), p=WALL_P)]
        h = round(lid_z - 0.01, 2)  # from the table to under the lid (whole cm: the centre at h / 2 is exact)
        sides = {"left": (1,), "right": (-1,), "both": (1, -1)}.get(walls, ())
        for sgn in sides:
            off = rng.uniform(0.13, 0.19)
            obs.append({"shape": "box", "size": [_r(lx), 0.02, _r(h)], "position": [_r(x + 0.02), _r(y + sgn * off), h / 2]})
        if walls == "back":
            off = rng.uniform(0.14, 0.18)
            obs.append({"shape": "box", "size": [0.02, _r(ly), _r(h)], "position": [_r(x + off), _r(y), h / 2]})
        for _ in range(int(rng.integers(0, 3))):
            for _try in range(100):
                bx, by = rng.uniform(0.3, 0.75), rng.uniform(-0.3, 0.3)
                if np.hypot(bx - x, by - y) >= 0.15:
                    break
            s, bh = rng.uniform(0.05, 0.08), round(rng.uniform(0.06, 0.14), 2)
            obs.append({"shape": "box", "size": [_r(s), _r(s), _r(bh)], "position": [_r(bx), _r(by), bh / 2]})
        scenes.append({"name": f"clutter_final_{i}",
                       "target": {"shape": "sphere", "radius": 0.05, "position": [_r(x), _r(y), _r(z)]},
                       "obstacles": obs, "_walls": walls})
    return scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=3003)
    ap.add_argument("--out", default="conf/scene/clutter_final.yaml")
    args = ap.parse_args()
    scenes = draw(args.seed)
    lines = ["# Final clutter set for the planner (issue 16): drawn once by benchmarks/make_clutter_final.py",
             f"# (seed {args.seed}) after every planner setting was frozen, scored once; do not redraw or edit.",
             "name: clutter_final", "kind: list", "scenes:"]
    for s in scenes:
        walls = s.pop("_walls")
        body = yaml.safe_dump([s], default_flow_style=None, sort_keys=False, width=200).rstrip().splitlines()
        lines.append(f"  {body[0]}   # walls: {walls}")
        lines += [f"  {ln}" for ln in body[1:]]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}: {len(scenes)} scenes")


if __name__ == "__main__":
    main()
