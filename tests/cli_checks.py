"""The CLI's result conventions, shared by the CLI test modules."""
from __future__ import annotations


def ok(result):
    """Exit 0 and no traceback; returns the result."""
    out = result.stdout + result.stderr
    assert result.exit_code == 0, (result.exit_code, out, result.exception)
    assert "Traceback" not in out
    return result


def error_line(result, *names) -> str:
    """The refusal convention: exit 2, one stderr line 'error: ...' naming each of names, no traceback."""
    out = result.stdout + result.stderr
    assert result.exit_code == 2, (result.exit_code, out, result.exception)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in out
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: "), lines[0]
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]
