"""A tiny test runner for scripts executed inside FreeCAD (freecadcmd / freecad).

freecadcmd exits 0 even when a script raises, so every script ends with
``run(tests)``, which runs each test function, writes the outcome to
$FC_TEST_RESULT (JSON: [{"name", "ok", "detail"}]) and leaves with
os._exit(0) only when every test passed (1 otherwise).
"""
import json
import os
import sys
import traceback


def run(tests):
    results = []
    for fn in tests:
        try:
            fn()
        except Exception:  # the runner reports every failure, whatever its type
            results.append({"name": fn.__name__, "ok": False, "detail": traceback.format_exc()})
        else:
            results.append({"name": fn.__name__, "ok": True, "detail": ""})
        mark = "PASS" if results[-1]["ok"] else "FAIL"
        sys.stdout.write("%s %s\n%s" % (mark, fn.__name__, results[-1]["detail"]))
        sys.stdout.flush()
    out = os.environ.get("FC_TEST_RESULT")
    if out:
        with open(out, "w") as fh:
            json.dump(results, fh)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0 if results and all(r["ok"] for r in results) else 1)


def close(a, b, tol, what=""):
    """Assert |a - b| <= tol elementwise for numbers or flat sequences."""
    a = list(a) if hasattr(a, "__iter__") else [a]
    b = list(b) if hasattr(b, "__iter__") else [b]
    assert len(a) == len(b), "%s: lengths %d != %d" % (what, len(a), len(b))
    worst = max(abs(x - y) for x, y in zip(a, b))
    assert worst <= tol, "%s: differ by %g > %g (%r vs %r)" % (what, worst, tol, a, b)


def record_step(path, volumes):
    """Note a STEP file for tests/test_freecad.py to read back with cascadio (FreeCAD volumes, mm^3)."""
    with open(os.path.join(os.environ["FC_TEST_WORK"], "step_files.jsonl"), "a") as fh:
        fh.write(json.dumps({"path": path, "volumes": sorted(volumes)}) + "\n")


def log_calls(path):
    """The fake CLI's call log: a list of argv lists."""
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]
