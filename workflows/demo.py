"""The paper's experiment end to end (`gripdesign demo`).

Sintov & Shapiro's run: a phone handset, a bottle and a banana, 400 contacts
each, mu = 0.6, 5-sided pyramids, Q > 0.1 -> 16 common solutions, best
quality 0.55, 8 hours in MATLAB. The demo does the same with the example
parts shipped in gripdesign.examples: init, add-part x 3, solve, export the
best design, checks it in MuJoCo when the sim extra is installed (workflows/simulate.py), and
reports the figures next to the paper's. Two scales (docs/torque-scales.md): "rho" (the
default torque scale, on the compact example parts that keep grasps there) and "paper"
(the paper's own wrench, on the parts at their real size: handset_real, bottle_real,
banana_real).
"""
from __future__ import annotations

import importlib.resources
import shutil
import time
from pathlib import Path

from gripdesign.engine.errors import GripError
from gripdesign.store.catalog import Project
from gripdesign.workflows.export import export_stored_design
from gripdesign.workflows.parts import AddRequest, add_part
from gripdesign.store.settings import TOML_NAME

PAPER_PARTS = ("phone_handset.stl", "bottle.stl", "banana.stl")
# the demo's scales: the torque scale, its parts, the note printed with the figures
SCALES = {
    "rho": (PAPER_PARTS, "Q scales differ: here unit friction-cone edges and torques divided by the part's largest "
                         "com-to-vertex distance (torque scale \"rho\", on compact parts that keep grasps there); "
                         "the paper's 0.55 is on its own scale (demo --scale paper)."),
    "paper": (("handset_real.stl", "bottle_real.stl", "banana_real.stl"),
              "Q on the paper's own scale: edges n + mu t, torques in N mm about the centre of mass, undivided "
              "(torque scale \"paper\"), on the parts at their real size."),
}
PAPER = {"solutions": 16, "best_q": 0.55, "hours": 8.0, "contacts": 400}
Q_NOTE = SCALES["rho"][1]


def example_file(name: str) -> Path:
    """Path of a shipped example part (package data of gripdesign.examples)."""
    res = importlib.resources.files("gripdesign.examples") / name
    if not res.is_file():
        raise GripError(f"example part {name!r} is not installed with gripdesign")
    return Path(str(res))


def _export_best(proj: Path, summary: dict, folder: Path, say) -> dict | None:
    """Export the best design some allowed template builds (the solve ranks those first and
    stores which template builds each: export takes the first that does); when the solve
    marked none buildable, the best design with --force, and the report lists why."""
    designs = summary["designs"]
    if not designs:
        return None
    best = next((d for d in designs if d.get("builds_with")), None)
    target = best or designs[0]
    say(f"exporting design {target['id']} ...")
    doc, where = export_stored_design(proj, target["id"], out=folder, force=best is None)
    refused = [] if best is not None else [f"{v['template']}: {'; '.join(v['reasons'])}"
                                           for v in target.get("buildable") or []]
    return {"design_id": target["id"], "template": doc["template"]["name"], "size": doc["template"]["size"],
            "folder": str(where), "failed_checks": doc["failed"], "refused": refused,
            "files": sorted(p.name for p in where.iterdir())}


def _fresh_project(out: Path, scale: str = "rho") -> Path:
    """out/project, created anew with grasp.torque_scale = scale; a previous demo project there is
    replaced, anything else refused."""
    out = Path(out).expanduser().absolute()
    if out.exists() and not out.is_dir():
        raise GripError("exists and is not a folder", out)
    proj = out / "project"
    if proj.exists():
        if not (proj / TOML_NAME).is_file():
            raise GripError("holds a 'project' folder that is not a gripdesign project; choose another --out", out)
        shutil.rmtree(proj)
    out.mkdir(parents=True, exist_ok=True)
    Project.init(proj).close()
    if scale != "rho":
        toml = proj / TOML_NAME
        toml.write_text(toml.read_text(encoding="utf-8").replace('torque_scale = "rho"', f'torque_scale = "{scale}"',
                                                                 1), encoding="utf-8")
    return proj


def run_demo(out: Path, contacts: int = 400, progress=None, message=None, scale: str = "rho") -> dict:
    """Run the paper's experiment into ``out`` (project/ and export/); returns the report dict.

    scale: "rho" (the default torque scale, compact parts) or "paper" (the paper's wrench, real-size
    parts); progress(stage, done, total); message(text) for one-line notes.
    """
    from gripdesign.workflows.solve import SolveRequest, solve

    if scale not in SCALES:
        raise GripError(f"unknown demo scale {scale!r} (use one of {', '.join(SCALES)})")
    t0 = time.perf_counter()
    proj = _fresh_project(out, scale)
    say = message or (lambda text: None)
    parts = []
    for name in SCALES[scale][0]:
        say(f"adding {name} ({contacts} contacts) ...")
        tick = (lambda d, t, n=name: progress(f"add-part {n}", d, t)) if progress else None
        parts.append(add_part(proj, AddRequest(file=example_file(name), contacts=contacts, count_fc=True),
                              progress=tick))
    say("solving ...")
    t1 = time.perf_counter()
    sol = solve(proj, SolveRequest(), progress=(lambda s, d, t: progress(f"solve: {s}", d, t)) if progress else None)
    export = _export_best(proj, sol, Path(out).expanduser().absolute() / "export", say)
    from gripdesign.workflows.simulate import demo_simulation  # the physics check of the export (the sim extra)

    simulation = demo_simulation(proj, export["folder"], say) if export else None
    return {
        "project": str(proj),
        "torque_scale": scale,
        "parts": [{k: p[k] for k in ("name", "n_contacts", "n_triplets", "n_fc", "n_grasps", "best_q", "seconds")}
                  for p in parts],
        "add_seconds": round(t1 - t0, 2),
        "designs": len(sol["designs"]),
        "best_worst_q": sol["designs"][0]["worst_q"] if sol["designs"] else None,
        "partial": len(sol.get("partial", [])),
        "cover": sol.get("cover"),
        "solve_seconds": sol.get("seconds"),
        "buildable": {"checked": sol.get("buildable_checked"), "counts": sol.get("buildable_counts"),
                      "seconds": sol.get("buildable_seconds")},
        "export": export,
        "simulation": simulation,
        "paper": PAPER,
        "q_note": SCALES[scale][1],
        "seconds": round(time.perf_counter() - t0, 2),
    }
