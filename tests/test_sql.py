"""The SQL lives in store/sql/<stage>.sql, by name (docs/internals.md, "The SQL"; store/statements.py).

- Every statement name the code uses exists, with the slots the call fills; every statement in the
  files is used (no dead SQL); names are literals at every call (so this scan sees them all).
- No .py file of the package outside the loader holds SQL: no string literal (docstrings aside)
  starts with an SQL keyword.
- No statement makes a temporary table (a stage that needs one must find and drop it by a query
  on duckdb_tables(), not from a list kept by hand).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from gripdesign.store import statements

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("engine", "store", "workflows", "plugin")
LOADER = ROOT / "store" / "statements.py"
# calls that take a statement name: (function name, index of the name argument)
NAMED = {"statement": 0, "slots": 0, "run_statement": 1, "relation": 1, "_rows": 1}
SQL_START = re.compile(r"\s*(SELECT|INSERT|CREATE|DELETE|UPDATE|DROP|ALTER|COPY|ATTACH|DETACH|WITH|PRAGMA|SET|"
                       r"BEGIN|COMMIT|ROLLBACK|UNION|FROM|WHERE|AND|OR|VALUES|EXPLAIN|CHECKPOINT)\b")


def _sources():
    for layer in LAYERS:
        yield from sorted((ROOT / layer).rglob("*.py"))


def _calls():
    """(path, line, name argument node, keyword names) of every call in store/ that takes a statement name
    (only store/ runs SQL: the scan below holds the other layers to that)."""
    for path in sorted((ROOT / "store").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        forwarding = {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef) and f.name in NAMED
                      for n in ast.walk(f)}  # a wrapper such as designs._rows passes its caller's name on
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or id(node) in forwarding:
                continue
            f = node.func
            fname = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
            if fname in NAMED and len(node.args) > NAMED[fname] and path != LOADER:
                yield path, node.lineno, node.args[NAMED[fname]], fname, {k.arg for k in node.keywords}


def test_every_statement_name_used_exists_with_its_slots_and_every_statement_is_used():
    known = statements.catalog()
    used, problems = set(), []
    for path, line, arg, fname, keywords in _calls():
        where = f"{path.relative_to(ROOT)}:{line}"
        if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
            problems.append(f"{where}: statement name is not a literal")
            continue
        if arg.value not in known:
            problems.append(f"{where}: no statement {arg.value!r}")
            continue
        used.add(arg.value)
        if fname in ("statement", "run_statement", "relation") and keywords != statements.slots(arg.value):
            problems.append(f"{where}: {arg.value!r} fills {sorted(keywords)}, takes {sorted(statements.slots(arg.value))}")
    used |= {"begin", "commit", "rollback"} & set(known)  # the loader's own transaction()
    assert problems == []
    assert sorted(set(known) - used) == []  # dead SQL


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _leading_text(node: ast.AST) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
    return None


def test_no_sql_outside_the_statement_files():
    found = []
    for path in _sources():
        if path == LOADER:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            text = _leading_text(node)
            if text is not None and id(node) not in docs and SQL_START.match(text):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {text[:60]!r}")
    assert found == []


def test_the_scan_sees_sql():
    """The two scans above, on code that breaks them."""
    tree = ast.parse('q = f"SELECT {x} FROM parts"\nr = " UNION ALL "\ns = "the select of a part"\n')
    hits = [t for n in ast.walk(tree) if (t := _leading_text(n)) is not None and SQL_START.match(t)]
    assert "SELECT {} FROM parts" in hits and " UNION ALL " in hits and not any("select" in h for h in hits)


def test_no_statement_makes_a_temporary_table():
    temp = re.compile(r"\bCREATE\s+(OR\s+REPLACE\s+)?(TEMP|TEMPORARY)\s+TABLE\b", re.I)
    assert [n for n, (_, sql) in statements.catalog().items() if temp.search(sql)] == []


def test_statement_files_parse_and_slots_are_filled_exactly():
    known = statements.catalog()
    assert {stage for stage, _ in known.values()} == set(statements.STAGES)
    text = statements.statement("count_part_rows", relation="contacts")
    assert text == "SELECT count(*) FROM contacts WHERE part_id = ?"
    with pytest.raises(TypeError, match="takes slots"):
        statements.statement("count_part_rows")
    with pytest.raises(TypeError, match="takes slots"):
        statements.statement("clear_grid", relation="x")
    for name, (_, sql) in known.items():
        assert sql and not sql.endswith(";") and "-- " not in sql, name


def test_a_header_twice_or_an_empty_statement_is_refused():
    with pytest.raises(ValueError, match="named twice"):
        statements._parse("x", "-- name: a\nSELECT 1\n-- name: a\nSELECT 2\n")
    with pytest.raises(ValueError, match="empty"):
        statements._parse("x", "-- name: a\n-- only a comment\n")
    got = statements._parse("x", "-- preamble\n\n-- name: a\n-- what it does\nSELECT 1\nFROM t;\n\n-- name: b\nSELECT 2\n")
    assert got == {"a": ("x", "SELECT 1\nFROM t"), "b": ("x", "SELECT 2")}
