"""`gripdesign check`: verify a project's catalog against its files, and remove debris.

Checks (each problem one line): every part's shard and mesh files exist and
match the checksums in the catalog; row counts of the fcgs / labelings views
and of contacts match the parts table; files under fcgs/, labels/ and
meshes/ that no part references (a crash's leftovers, temporary names) are
debris. ``repair`` deletes debris and empty partition folders, drops parts
whose files are missing or corrupt (they must be added again) and rebuilds
the views, all under the project lock and in one transaction.
"""
from __future__ import annotations

from pathlib import Path

from gripdesign.store import schema
from gripdesign.store.catalog import Project, project_lock, sha256_file

_FILE_KEYS = (("fcgs_file", "fcgs_sha256"), ("labels_file", "labels_sha256"), ("mesh_file", "mesh_sha256"))


def _part_problems(pr: Project, row: dict) -> list[str]:
    problems = []
    for fkey, hkey in _FILE_KEYS:
        path = pr.path / row[fkey]
        if not path.is_file():
            problems.append(f"part {row['name']!r}: missing {row[fkey]}")
        elif sha256_file(path) != row[hkey]:
            problems.append(f"part {row['name']!r}: {row[fkey]} does not match its checksum")
    return problems


def _count_problems(pr: Project, row: dict) -> list[str]:
    pid = row["part_id"]
    out = []
    for view, col in (("fcgs", "n_grasps"), ("labelings", "n_labelings")):
        got = pr.con.execute(f"SELECT count(*) FROM {view} WHERE part_id = ?", [pid]).fetchone()[0]
        if got != row[col]:
            out.append(f"part {row['name']!r}: {view} has {got} rows, catalog says {row[col]}")
    got = pr.con.execute("SELECT count(*) FROM contacts WHERE part_id = ?", [pid]).fetchone()[0]
    if got != row["n_contacts"]:
        out.append(f"part {row['name']!r}: {got} contacts stored, catalog says {row['n_contacts']}")
    return out


def _debris(pr: Project, rows: list[dict]) -> list[Path]:
    referenced = {pr.path / r[k] for r in rows for k, _ in _FILE_KEYS}
    found = []
    for sub in (schema.FCGS_DIR, schema.LABELS_DIR, schema.MESH_DIR):
        base = pr.path / sub
        if base.is_dir():
            found += [p for p in sorted(base.rglob("*")) if p.is_file() and p not in referenced]
    return found


def check_project(project_dir: Path | None, repair: bool = False, message=None) -> dict:
    """Return {"ok", "problems", "debris", "repaired"}; with repair, fix what can be fixed."""
    with Project.open(project_dir, read_only=True) as pr:
        root = pr.path
    if not repair:
        with Project.open(root, read_only=True) as pr:
            return _inspect(pr)
    with project_lock(root, message):
        with Project.open(root) as pr:
            report = _inspect(pr)
            broken = {p.split("'")[1] for p in report["problems"] if p.startswith("part '")}
            with pr.transaction() as con:
                for name in sorted(broken):
                    pid = pr.part(name)["part_id"]
                    con.execute("DELETE FROM contacts WHERE part_id = ?", [pid])
                    con.execute("DELETE FROM parts WHERE part_id = ?", [pid])
                pr._refresh_views()
            rows = pr.parts()
            debris = _debris(pr, rows)
            for path in debris:
                path.unlink()
            for sub in (schema.FCGS_DIR, schema.LABELS_DIR, schema.MESH_DIR):
                for d in sorted((root / sub).glob("part_id=*")):
                    if d.is_dir() and not any(d.iterdir()):
                        d.rmdir()
            repaired = [f"removed debris {p.relative_to(root)}" for p in debris]
            repaired += [f"dropped damaged part {n!r} (add it again)" for n in sorted(broken)]
            return {"ok": True, "problems": report["problems"], "debris": report["debris"], "repaired": repaired}


def _inspect(pr: Project) -> dict:
    rows = pr.parts()
    problems = [p for row in rows for p in _part_problems(pr, row)]
    if not problems:  # the views read every listed file: count only when all are sound
        problems = [p for row in rows for p in _count_problems(pr, row)]
    debris = [str(p.relative_to(pr.path)) for p in _debris(pr, rows)]
    return {"ok": not problems and not debris, "problems": problems, "debris": debris, "repaired": []}
