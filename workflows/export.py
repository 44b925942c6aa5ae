"""`gripdesign export`: a stored design to finger STL, the gripper, a USD stage, pictures and design.json.

The design is judged by every allowed template (the same function solve calls buildable with) and
written by the first that builds it (workflows/writers.py: atomic, a temp folder renamed into place).
"""
from __future__ import annotations

from pathlib import Path

from gripdesign.engine.errors import GripError
from gripdesign.store.catalog import Project


def export_stored_design(project_dir, design_id: int, template: str | None = None, out: Path | None = None,
                         force: bool = False, size: str | None = None) -> tuple[dict, Path]:
    """Export design ``design_id`` of a project; returns (design.json dict, output folder).

    template: the template to use; default the first the project allows (gripper.templates,
    or gripper.template) that builds the design (workflows.buildable.judge_templates); size: only
    that size of each template (default: the smallest that builds). A design no template
    builds is refused with each template's failing checks and the best buildable design's id
    (force writes the first template's build anyway). out defaults to
    <project>/exports/design_<id> (parents created); see workflows.writers.
    """
    from gripdesign.workflows.buildable import judge_templates, part_loads, refusal
    from gripdesign.store.designs import best_buildable, load_design
    from gripdesign.workflows.writers import check_target, write_export
    from gripdesign.store.templates import project_templates, project_toml, template_series

    with Project.open(project_dir, read_only=True) as pr:  # closed before the slow part
        origin = project_toml(pr.path)
        names = [template] if template else None
        for name in names or project_templates(pr.settings, origin):  # refuse a bad template or size first
            template_series(pr.settings, name, size, origin)
        if out is not None:
            check_target(out)  # refuse a bad folder before any work
        design = load_design(pr, design_id)
        meshes = {pg.part: pr.mesh(pg.part_id) for pg in design.parts}
        loads = part_loads(pr.settings, pr.parts())
        target = Path(out) if out is not None else pr.path / "exports" / f"design_{design_id}"
        settings, mu, best = pr.settings, pr.settings.grasp.mu, best_buildable(pr.con)
    judgements = judge_templates(design, meshes, settings, loads, origin, names, size, first_pass=True)
    chosen = next((j for j in judgements if j.verdict.passed), None)
    if chosen is None and template is None and not force:
        raise GripError(refusal(design_id, judgements, best))
    doc = write_export(design, meshes, chosen or judgements[0], target, force=force, mu=mu, parents=out is None)
    return doc, target.expanduser().absolute()
