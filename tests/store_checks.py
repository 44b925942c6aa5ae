"""What add-part stored that must not depend on how it ran (workers, executor, hash seed)."""
from __future__ import annotations

from pathlib import Path

from gripdesign.store.catalog import Project
from gripdesign.workflows.parts import AddRequest, add_part

TIMINGS = ("seconds", "added_at")  # parts columns that record the run, not the result
FILES = ("fcgs_file", "labels_file", "mesh_file")


def stored(project) -> dict:
    """The one part's row (less TIMINGS), its contacts, the grid table and the bytes of its files."""
    with Project.open(project, read_only=True) as pr:
        (row,) = pr.parts()
        out = {"row": {k: v for k, v in row.items() if k not in TIMINGS}}
        out["contacts"] = pr.con.execute("SELECT * FROM contacts ORDER BY ALL").fetchall()
        out["grid"] = pr.con.execute("SELECT * FROM grid ORDER BY ALL").fetchall()
        out["bytes"] = {k: (project / row[k]).read_bytes() for k in FILES}
    return out


def project_with(folder, files, contacts: int) -> Path:
    """A new project ``folder/proj`` (default settings) holding the part ``files`` (paths, added in
    order in this process, named after their files, ``contacts`` contacts each); its path."""
    proj = Path(folder) / "proj"
    Project.init(proj).close()
    for path in files:
        add_part(proj, AddRequest(file=path, contacts=contacts))
    return proj
