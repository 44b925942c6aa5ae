"""Every SQL statement of the store, by name: the loader of store/sql/<stage>.sql.

A file holds one stage's statements (docs/internals.md, "The SQL"), each under a header line
``-- name: <statement_name>``; the comment lines below a header say what it does, the text up to
the next header is the statement (its trailing ``;`` dropped, comment lines left out). Values are
DuckDB parameters (``?`` or ``$name``); what cannot be bound (an identifier, a column list built
from store/schema.py, a literal inside a view definition, a predicate built from template
constants) is a ``{slot}`` that ``statement(name, slot=text)`` fills. Code refers to statements by
name only (tests/test_sql.py: every name used exists, every statement is used, no SQL elsewhere).
"""
from __future__ import annotations

import contextlib
import functools
import re
from importlib import resources

import duckdb

_HEADER = re.compile(r"^-- name: ([a-z][a-z0-9_]*)[ \t]*$", re.M)
_SLOT = re.compile(r"\{([a-z][a-z0-9_]*)\}")
STAGES = ("catalog", "parts", "views", "solve", "designs", "check")  # store/sql/<stage>.sql


def _parse(stage: str, text: str) -> dict[str, tuple[str, str]]:
    """{name: (stage, statement text)} of one file's text."""
    out = {}
    pieces = _HEADER.split(text)  # [preamble, name1, body1, name2, body2, ...]
    for name, body in zip(pieces[1::2], pieces[2::2]):
        lines = [line for line in body.splitlines() if not line.lstrip().startswith("--")]
        sql = "\n".join(lines).strip()
        sql = sql[:-1].rstrip() if sql.endswith(";") else sql
        if not sql or name in out:
            raise ValueError(f"store/sql/{stage}.sql: statement {name!r} is {'empty' if not sql else 'named twice'}")
        out[name] = (stage, sql)
    return out


@functools.cache
def catalog() -> dict[str, tuple[str, str]]:
    """{statement name: (stage, text)} of every statement in store/sql/ (read once)."""
    out: dict[str, tuple[str, str]] = {}
    folder = resources.files("gripdesign.store").joinpath("sql")
    for stage in STAGES:
        for name, entry in _parse(stage, folder.joinpath(f"{stage}.sql").read_text(encoding="utf-8")).items():
            if name in out:
                raise ValueError(f"statement {name!r} is in store/sql/{out[name][0]}.sql and {stage}.sql")
            out[name] = entry
    return out


def slots(name: str) -> set[str]:
    """The ``{slot}`` names of statement ``name``."""
    return set(_SLOT.findall(catalog()[name][1]))


def statement(name: str, **fill) -> str:
    """The text of statement ``name`` with its ``{slot}``s filled from ``fill`` (exactly those)."""
    text = catalog()[name][1]
    want = set(_SLOT.findall(text))
    if want != set(fill):
        raise TypeError(f"statement {name!r} takes slots {sorted(want)}, given {sorted(fill)}")
    return _SLOT.sub(lambda m: str(fill[m.group(1)]), text)


def run_statement(con, name: str, params=None, **fill):
    """Execute statement ``name`` (slots from ``fill``) on ``con`` with ``params`` (a list for ``?``,
    a dict for ``$name``); returns the connection's result."""
    sql = statement(name, **fill)
    return con.execute(sql) if params is None else con.execute(sql, params)


def relation(con, name: str, params=None, **fill):
    """Statement ``name`` as a DuckDB relation (``con.sql``: arrow output without a copy)."""
    return con.sql(statement(name, **fill), params=params)


def union_all(selects) -> str:
    """The UNION ALL of SELECT texts (a view over several shards)."""
    return " UNION ALL ".join(selects)


def all_of(predicates) -> str:
    """The conjunction of predicate texts."""
    return " AND ".join(predicates)


def any_of(predicates) -> str:
    """The disjunction of predicate texts, each in parentheses."""
    return " OR ".join(f"({p})" for p in predicates)


@contextlib.contextmanager
def transaction(con):
    """One DuckDB transaction on ``con``: committed when the block ends, rolled back when it raises."""
    run_statement(con, "begin")
    try:
        yield con
    except BaseException:
        with contextlib.suppress(duckdb.Error):  # a failed rollback must not hide the error that caused it
            run_statement(con, "rollback")
        raise
    run_statement(con, "commit")
