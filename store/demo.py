"""The paper's experiment end to end (`gripdesign demo`), and exporting a stored design.

Sintov & Shapiro's run: a phone handset, a bottle and a banana, 400 contacts
each, mu = 0.6, 5-sided pyramids, Q > 0.1 -> 16 common solutions, best
quality 0.55, 8 hours in MATLAB. The demo does the same with the example
parts shipped in gripdesign.examples: init, add-part x 3, solve, export the
best design, checks it in MuJoCo when the sim extra is installed (store/simulate.py), and
reports the figures next to the paper's.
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
PAPER = {"solutions": 16, "best_q": 0.55, "hours": 8.0, "contacts": 400}
Q_NOTE = ("Q scales differ: ours uses unit friction-cone edges and torques divided by the part's largest "
          "com-to-vertex distance (DESIGN.md); the paper's 0.55 is on its own, unstated scale.")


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


def _fresh_project(out: Path) -> Path:
    """out/project, created anew; a previous demo project there is replaced, anything else refused."""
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
    return proj


def run_demo(out: Path, contacts: int = 400, progress=None, message=None) -> dict:
    """Run the paper's experiment into ``out`` (project/ and export/); returns the report dict.

    progress(stage, done, total); message(text) for one-line notes.
    """
    from gripdesign.store.solve import SolveRequest, solve

    t0 = time.perf_counter()
    proj = _fresh_project(out)
    say = message or (lambda text: None)
    parts = []
    for name in PAPER_PARTS:
        say(f"adding {name} ({contacts} contacts) ...")
        tick = (lambda d, t, n=name: progress(f"add-part {n}", d, t)) if progress else None
        parts.append(add_part(proj, AddRequest(file=example_file(name), contacts=contacts, count_fc=True),
                              progress=tick))
    say("solving ...")
    sol = solve(proj, SolveRequest(), progress=(lambda s, d, t: progress(f"solve: {s}", d, t)) if progress else None)
    export = _export_best(proj, [d["id"] for d in sol["designs"]], Path(out).expanduser().absolute() / "export", say)
    from gripdesign.store.simulate import demo_simulation  # the physics check of the export (the sim extra)

    simulation = demo_simulation(proj, export["folder"], say) if export else None
    return {
        "project": str(proj),
        "parts": [{k: p[k] for k in ("name", "n_contacts", "n_triplets", "n_fc", "n_grasps", "best_q", "seconds")}
                  for p in parts],
        "designs": len(sol["designs"]),
        "best_worst_q": sol["designs"][0]["worst_q"] if sol["designs"] else None,
        "partial": len(sol.get("partial", [])),
        "cover": sol.get("cover"),
        "solve_seconds": sol.get("seconds"),
        "export": export,
        "simulation": simulation,
        "paper": PAPER,
        "q_note": Q_NOTE,
        "seconds": round(time.perf_counter() - t0, 2),
    }
