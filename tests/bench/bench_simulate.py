"""Benchmark: the physics check's convex pieces, its time per part, and its parameters.

    python tests/bench/bench_simulate.py                      # the demo's export and the cylinder twins
    python tests/bench/bench_simulate.py --demo /tmp/demo19   # an existing `gripdesign demo --out` folder
    python tests/bench/bench_simulate.py --coacd 0.02 --skip-params

1. Convex pieces of every mesh of the demo's export (fingers, palm, parts), computed afresh:
   the mesh's own hull (what MuJoCo alone would collide), gripdesign's exact plane cuts
   (engine.convex, simulate.concavity_mm), the first version's loop (tests/convex_reference.py:
   every body of every candidate plane measured, one matrix of all samples and facets each;
   "same": the same pieces) and CoACD at a threshold (--coacd,
   its default 0.05): seconds, pieces, and the measured depth of the real surface inside the
   pieces' hulls (mm). Then the check's own decomposition (workflows.simulate.pieces_for, the palm at
   its 5 mm bound) of all the meshes into an empty cache, by 1 and by 2 worker processes.
2. Per part of the demo's design and of the cylinder twins (tests/export_cases.py, centric3):
   the sequence's wall and CPU seconds, steps and microseconds per step, with the defaults.
3. The parameters (docs/simulate.md): each variant of engine.simmodel.SimParams against the
   defaults, per part: holds, worst slip mm / deg, least force ratio, seconds.

The demo folder is made with `gripdesign demo` (400 contacts) when missing. Not part of the
test run; speed is never asserted. The load average is printed at the start and the end.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
VARIANTS = {
    "defaults": {},
    "noslip 0": {"noslip_iterations": 0},
    "impratio 1": {"impratio": 1.0},
    "timestep 0.5 ms": {"timestep": 0.0005},
    "solref 0.002 s": {"solref": (0.002, 1.0)},
    "condim 3": {"condim": 3},
    "Euler": {"integrator": "Euler"},
}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def demo_folder(path: Path | None) -> tuple[Path, Path]:
    """(project, export folder) of a demo run (made here when missing)."""
    from gripdesign.workflows.demo import run_demo

    out = path or Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "gripdesign-bench" / "demo"
    if not (out / "export" / "design.json").is_file():
        print(f"running gripdesign demo into {out} ...", flush=True)
        run_demo(out)
    return out / "project", out / "export"


def twins_folder() -> tuple[Path, Path]:
    """(project, export folder) of the cylinder twins (tests/export_cases.py), centric3."""
    sys.path.insert(0, str(HERE.parent))
    from export_cases import cylinder, moved
    from sim_cases import planted_project

    from gripdesign.workflows.export import export_stored_design

    root = Path(tempfile.mkdtemp(prefix="gripdesign-bench-twins-"))
    proj = planted_project(root, [cylinder("can_a"), moved(cylinder("can-b", radius=20.6, height=50), 11)])
    return proj, export_stored_design(proj, 1, template="centric3")[1]


def pieces_table(folder: Path, tol: float, coacd: float | None) -> None:
    sys.path.insert(0, str(HERE.parent))
    from convex_reference import exhaustive_cut_pieces, matrix_concavity, same_pieces

    from gripdesign.engine.convex import coacd_pieces, concavity, convex_pieces, surface_depth
    from gripdesign.workflows.simulate import read_export

    exp = read_export(folder)
    doc = exp["doc"]
    meshes = [(name, m) for name, m in zip(doc["fingers"], exp["fingers"])]
    meshes += [(doc["palm"], exp["palm"])] if exp["palm"] is not None else []
    meshes += [(e["part"], m) for e, m, _ in exp["parts"]]
    print(f"\n1. convex pieces (concavity_mm {tol:g}; depth: the real surface inside the pieces' hulls, mm)")
    print(f"{'mesh':16s} {'faces':>6s} {'own hull depth':>15s} | {'cuts s':>7s} {'pieces':>6s} {'depth':>6s}"
          + f" | {'first s':>7s} {'same':>5s}"
          + (f" | {f'coacd {coacd:g} s':>12s} {'pieces':>6s} {'depth':>6s}" if coacd else ""))
    for name, m in meshes:
        own = concavity(m.vertices, m.faces)[0]
        t0 = time.perf_counter()
        cuts = convex_pieces(m.vertices, m.faces, tol, 64, "cuts")
        t_cuts = time.perf_counter() - t0
        row = f"{name:16s} {len(m.faces):6d} {own:15.2f} | {t_cuts:7.2f} {len(cuts.hulls):6d} {cuts.depth:6.2f}"
        t0 = time.perf_counter()
        twin = convex_pieces(m.vertices, m.faces, tol, 64, "cuts") if cuts.method == "hull" else \
            exhaustive_cut_pieces(m.vertices, m.faces, tol, 64, matrix_concavity)
        row += f" | {time.perf_counter() - t0:7.2f} {str(same_pieces(cuts, twin)):>5s}"
        if coacd:
            t0 = time.perf_counter()
            co = coacd_pieces(m.vertices, m.faces, coacd, 64)
            t_co = time.perf_counter() - t0
            row += f" | {t_co:12.2f} {len(co.hulls):6d} {surface_depth(m.vertices, m.faces, list(co.hulls)):6.2f}"
        print(row, flush=True)
    check_pieces(exp, tol)


def check_pieces(exp: dict, tol: float) -> None:
    """Wall seconds of the check's decomposition of every mesh into an empty cache, 1 and 2 workers."""
    from gripdesign.workflows.simulate import FIXED_CONCAVITY_MM, pieces_for

    jobs = [(m, tol) for m in exp["fingers"]] + [(m, tol) for _, m, _ in exp["parts"]]
    jobs += [(exp["palm"], FIXED_CONCAVITY_MM)] if exp["palm"] is not None else []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as root:
            t0 = time.perf_counter()
            pieces_for(Path(root), jobs, 64, "cuts", workers=workers)
            print(f"the check's {len(jobs)} meshes, {workers} worker{'s' * (workers > 1)}: "
                  f"{time.perf_counter() - t0:.2f} s wall (load {_load()})", flush=True)


def _run(prep, params, label: str) -> list[dict]:
    from gripdesign.engine.simmodel import build_mjcf, compile_model
    from gripdesign.engine.simrun import run_part
    from gripdesign.workflows.simulate import imbalance, verdict

    scene = dataclasses.replace(prep.scene, params=params)
    sim = prep.settings.simulate
    net, direction = imbalance(scene)
    rows = []
    for entry, part, _ in prep.parts:
        model = compile_model(build_mjcf(scene, part))
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_part(model, scene, part, sim.shake_hz)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        v = verdict(run, sim, net, direction, float(sum(scene.actuation.forces_n)))
        rows.append({"variant": label, "part": entry["part"], "wall": wall, "cpu": cpu, "steps": run.steps, **v})
    return rows


def timing_table(preps: dict) -> None:
    from gripdesign.engine.simmodel import SimParams

    print("\n2. the sequence per part, defaults (wall s, CPU s, steps, us per step)")
    for name, prep in preps.items():
        for r in _run(prep, SimParams(), "defaults"):
            print(f"{name:8s} {r['part']:16s} {r['wall']:7.2f} {r['cpu']:7.2f} {r['steps']:6d} "
                  f"{1e6 * r['wall'] / r['steps']:7.0f}  {'holds' if r['holds'] else 'fails'}", flush=True)


def params_table(preps: dict) -> None:
    from gripdesign.engine.simmodel import SimParams

    print("\n3. parameters: result, worst slip mm / deg, least force ratio, wall s")
    for label, change in VARIANTS.items():
        params = dataclasses.replace(SimParams(), **change)
        cells = []
        for name, prep in preps.items():
            for r in _run(prep, params, label):
                state = "holds" if r["holds"] else ("dropped" if not r["held"] else "slips")
                cells.append(f"{r['part']}: {state} {r['slip_mm']:.2f}/{r['slip_deg']:.2f} "
                             f"r{r['min_force_ratio']:.2f} {r['wall']:.1f}s")
        print(f"{label:16s} " + "; ".join(cells), flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demo", type=Path, default=None, help="a `gripdesign demo --out` folder (made when missing)")
    ap.add_argument("--coacd", type=float, default=0.05, help="CoACD's threshold in table 1 (its default 0.05; "
                                                                "0 leaves CoACD out)")
    ap.add_argument("--skip-params", action="store_true", help="leave table 3 out")
    args = ap.parse_args(argv)
    from gripdesign.workflows.simulate import prepare

    print(f"load average at start: {_load()}")
    demo_proj, demo_export = demo_folder(args.demo)
    twins_proj, twins_export = twins_folder()
    prep = prepare(demo_proj, demo_export)
    pieces_table(demo_export, prep.settings.simulate.concavity_mm, args.coacd or None)
    preps = {"demo": prep, "twins": prepare(twins_proj, twins_export)}
    timing_table(preps)
    if not args.skip_params:
        params_table(preps)
    print(f"\nload average at the end: {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
