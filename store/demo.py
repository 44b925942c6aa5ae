"""The paper's experiment end to end (`gripdesign demo`), and exporting a stored design.

Sintov & Shapiro's run: a phone handset, a bottle and a banana, 400 contacts
each, mu = 0.6, 5-sided pyramids, Q > 0.1 -> 16 common solutions, best
quality 0.55, 8 hours in MATLAB. The demo does the same with the example
parts shipped in gripdesign.examples: init, add-part x 3, solve, export the
best design, and reports the figures next to the paper's. Two scales
(docs/torque-scales.md): "rho" (the default torque scale, on the compact
example parts that keep grasps there) and "paper" (the paper's own wrench, on
the parts at their real size: handset_real, bottle_real, banana_real).
"""
from __future__ import annotations

import importlib.resources
import shutil
import time
from pathlib import Path

from gripdesign.engine.errors import GripError
from gripdesign.store.catalog import Project
from gripdesign.store.parts import AddRequest, add_part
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


def export_stored_design(project_dir, design_id: int, template: str | None = None, out: Path | None = None,
                         force: bool = False) -> tuple[dict, Path]:
    """Export design ``design_id`` of a project; returns (design.json dict, output folder).

    out defaults to <project>/exports/design_<id> (parents created); see store.exporter.
    """
    from gripdesign.store.designs import load_design
    from gripdesign.store.exporter import check_target, export_design
    from gripdesign.store.templates import project_toml, template_for

    with Project.open(project_dir, read_only=True) as pr:  # closed before the slow part
        tmpl = template_for(pr.settings, template, origin=project_toml(pr.path))
        if out is not None:
            check_target(out)  # refuse a bad folder before any work
        design = load_design(pr, design_id)
        meshes = {pg.part: pr.mesh(pg.part_id) for pg in design.parts}
        target = Path(out) if out is not None else pr.path / "exports" / f"design_{design_id}"
        mu = pr.settings.grasp.mu
    doc = export_design(design, meshes, tmpl, target, force=force, mu=mu, parents=out is None)
    return doc, target.expanduser().absolute()


def _export_best(proj: Path, ranked: list[int], folder: Path, say) -> dict | None:
    """Export the best-ranked design whose export checks pass with some template.

    Tries the project's template first, then the others, for the top designs in rank
    order; when none passes, writes the best design with the project's template and
    --force, and the report lists the failed checks.
    """
    from gripdesign.store.templates import template_names

    if not ranked:
        return None
    with Project.open(proj, read_only=True) as pr:
        first = pr.settings.gripper.template
    templates = [first] + [t for t in template_names() if t != first]
    refused = []
    for design_id in ranked[:5]:
        for tmpl in templates:
            say(f"exporting design {design_id} with template {tmpl} ...")
            try:
                doc, where = export_stored_design(proj, design_id, template=tmpl, out=folder)
            except GripError as exc:
                refused.append(str(exc))
                continue
            return _export_info(design_id, tmpl, doc, where, refused)
    doc, where = export_stored_design(proj, ranked[0], template=first, out=folder, force=True)
    return _export_info(ranked[0], first, doc, where, refused)


def _export_info(design_id: int, template: str, doc: dict, where: Path, refused: list[str]) -> dict:
    return {"design_id": design_id, "template": template, "folder": str(where), "failed_checks": doc["failed"],
            "refused": refused, "files": sorted(p.name for p in where.iterdir())}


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
    from gripdesign.store.solve import SolveRequest, solve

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
    export = _export_best(proj, [d["id"] for d in sol["designs"]], Path(out).expanduser().absolute() / "export", say)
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
        "export": export,
        "paper": PAPER,
        "q_note": SCALES[scale][1],
        "seconds": round(time.perf_counter() - t0, 2),
    }
