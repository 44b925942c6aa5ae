"""`gripdesign check`: verify a project's catalog against its files, and remove debris.

Checks (each problem one line): every part's shard and mesh files exist and
match the sha256 checksums in the catalog; row counts of the fcgs / labelings
views and of contacts match the parts table; no contacts belong to a part that
is not catalogued; the stored views list exactly this folder's committed files
(a moved or copied project, or a view edited by hand, needs them rewritten).
Files under fcgs/, labels/ and meshes/ that no part references (a crash's
leftovers, temporary names, anything put there by hand) are debris.
``repair`` deletes debris and empty partition folders, drops parts whose files
are missing or corrupt (they must be added again) and orphaned contacts, and
rewrites the views, all under the project lock and in one transaction.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.store.locks import project_lock

_DIRS = (schema.FCGS_DIR, schema.LABELS_DIR, schema.MESH_DIR)
_TEMP_RE = re.compile(r"\.tmp-(\d{1,9})-")


def _count_problems(pr: Project, row: dict) -> list[str]:
    got = pr.row_counts(int(row["part_id"]))
    out = [f"part {row['name']!r}: {view} has {got[view]} rows, catalog says {row[col]}"
           for view, col in (("fcgs", "n_grasps"), ("labelings", "n_labelings")) if got[view] != row[col]]
    if got["contacts"] != row["n_contacts"]:
        out.append(f"part {row['name']!r}: {got['contacts']} contacts stored, catalog says {row['n_contacts']}")
    return out


def _debris(pr: Project, rows: list[dict]) -> list[Path]:
    """Unreferenced files, except the temporary files of a live process (an add-part spooling its
    shards while it computes: .tmp-<pid>-...)."""
    referenced = {pr.path / r[k] for r in rows for k in ("fcgs_file", "labels_file", "mesh_file")}
    found = []
    for sub in _DIRS:
        base = pr.path / sub
        if base.is_dir():
            found += [p for p in sorted(base.rglob("*"))
                      if not p.is_dir() and p not in referenced and not _live_temp(p.name)]
    return found


def _live_temp(name: str) -> bool:
    m = _TEMP_RE.match(name)
    if m is None:
        return False
    try:
        os.kill(int(m.group(1)), 0)
    except (ProcessLookupError, OverflowError):  # gone (or no such pid)
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _inspect(pr: Project) -> tuple[dict, set[int]]:
    """The report of check_project, and the part_ids whose files are damaged."""
    rows = pr.parts()
    problems, broken = [], set()
    for row in rows:
        lines = pr.file_problems(row)
        problems += lines
        if lines:
            broken.add(int(row["part_id"]))
    if not problems:  # the views read every listed file: count only when all are sound
        for row in rows:
            lines = _count_problems(pr, row)
            problems += lines
            if lines:
                broken.add(int(row["part_id"]))
    problems += [f"contacts of part_id {pid}, which is not in the catalog" for pid in pr.orphan_contact_parts()]
    if not broken:
        problems += [f"the stored view {v} does not list exactly the committed files of {pr.path} (moved or copied "
                     "project?)" for v in pr.stale_views()]
    debris = [str(p.relative_to(pr.path)) for p in _debris(pr, rows)]
    report = {"ok": not problems and not debris, "problems": problems, "debris": debris, "repaired": []}
    return report, broken


def check_project(project_dir: Path | None, repair: bool = False, message=None) -> dict:
    """Return {"ok", "problems", "debris", "repaired"}; with repair, fix what can be fixed.

    Without repair the project is only read (nothing on disk changes). With repair, "problems"
    and "debris" are what was found, "remaining" what a second look still finds (empty when
    repaired) and "ok" whether the project is sound now.
    """
    with Project.open(project_dir, read_only=True, message=message) as pr:
        root = pr.path
        if not repair:
            return _inspect(pr)[0]
    with project_lock(root, message):
        with Project.open(root, message=message) as pr:
            report, broken = _inspect(pr)
            names = {int(r["part_id"]): r["name"] for r in pr.parts()}
            orphans = pr.orphan_contact_parts()
            pr.drop_part_rows(sorted(broken) + orphans)
            debris = _debris(pr, pr.parts())
            for path in debris:
                path.unlink()
            for sub in _DIRS:
                for d in sorted((root / sub).glob("part_id=*")):
                    if d.is_dir() and not any(d.iterdir()):
                        d.rmdir()
            repaired = [f"removed debris {p.relative_to(root)}" for p in debris]
            repaired += [f"dropped damaged part {names[pid]!r} (add it again)" for pid in sorted(broken)]
            repaired += [f"dropped the contacts of part_id {pid}" for pid in orphans]
            stale = [p for p in report["problems"] if p.startswith("the stored view")]
            repaired += [f"rewrote the stored views fcgs, labelings for {root}"] if stale else []
            after, _ = _inspect(pr)
            return {"ok": after["ok"], "problems": report["problems"], "debris": report["debris"],
                    "repaired": repaired, "remaining": after["problems"] + after["debris"]}
