"""Cost of placing the per-course terrain pool (issue 10) on the CPU backend, per simulation: through
`place_static_boxes` (no mj_setConst) against five `set_model_field` writes (issue 10's first version,
two of which trigger MuJoCo's constants recomputation). Side by side in one run, alternating.

    python bench/place_static_boxes.py [--num-envs 64] [--repeats 20]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import robots  # noqa: E402
from envs.backend import MujocoBatchBackend  # noqa: E402
from envs.scene import build_scene  # noqa: E402
from envs.sim_config import SimCfg  # noqa: E402
from envs.terrain import Terrain, TerrainCfg  # noqa: E402
from envs.terrain.course_boxes import terrain_physics  # noqa: E402
from vbcom.precision import cpu_model  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    cfg = TerrainCfg(num_rows=2, num_cols=3, max_init_level=1,
                     terrain_proportions={"gap": 1 / 3, "hurdle": 1 / 3, "obstacle": 1 / 3})
    phys = terrain_physics(Terrain(cfg), "course", 1.0)
    be = MujocoBatchBackend(build_scene(robots.load("g1"), phys, SimCfg()).model, args.num_envs, 1)
    phys.bind(be)
    g = phys.geom_ids

    def fields(ids, rows, cols):
        half = phys.half[rows, cols]
        aabb = np.concatenate([np.zeros_like(half), half], 2)
        for name, idx, v in (("geom_pos", g, phys.pos[rows, cols]), ("geom_size", g, half),
                             ("geom_rgba", g, phys.rgba[rows, cols]), ("geom_rbound", g, np.linalg.norm(half, axis=2)),
                             ("geom_aabb", g, aabb)):
            values = np.array(be.model_field(name)[ids])
            values[:, idx] = v
            be.set_model_field(name, values, ids)

    def place(ids, rows, cols):
        be.place_static_boxes(ids, g, phys.pos[rows, cols], phys.half[rows, cols], phys.rgba[rows, cols])

    print(f"{cpu_model()}; G1 course pool of {phys.size} boxes, {args.num_envs} sims, {args.repeats} repeats")
    for nids in sorted({1, min(16, args.num_envs), args.num_envs}):
        ids, t = np.arange(nids), {"set_model_field x5": 0.0, "place_static_boxes": 0.0}
        for r in range(args.repeats):
            for name, fn in (("set_model_field x5", fields), ("place_static_boxes", place)):
                t0 = time.perf_counter()
                fn(ids, np.full(nids, r % 2), np.full(nids, r % 3))  # another tile every repeat
                t[name] += time.perf_counter() - t0
        a, b = (t[n] / args.repeats / nids * 1e3 for n in t)
        print(f"{nids:4d} sims per call: set_model_field x5 {a:.3f} ms/sim, place_static_boxes {b:.4f} ms/sim, "
              f"ratio {a / b:.0f}x")


if __name__ == "__main__":
    main()
