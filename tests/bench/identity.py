"""Behaviour identical across a refactor: the same shards byte for byte and the same `solve --json`.

    python tests/bench/identity.py --before /tmp/venv-pre17/bin/python
                                   [--solve-before /tmp/venv-main17/bin/python] [--after PYTHON]
                                   [--contacts 400] [--parts sphere-like,box-like,...] [--tmp DIR] [--keep]

Each build is an interpreter with gripdesign installed (a venv of another checkout: e.g.
`git worktree add /tmp/pre17 e10ab6f && python3.11 -m venv /tmp/venv-pre17 &&
/tmp/venv-pre17/bin/pip install -e '/tmp/pre17[test]'`); --after defaults to this interpreter.
With that build's own `gripdesign` command, each build, in a fresh folder of its own:
- makes a project and adds the benchmark parts of tests/bench/bench_addpart.py (the three
  synthetic ones and the shipped examples; the same STL files for every build, written once here)
  with --contacts N each, then solves it;
- runs `gripdesign demo` (its project: the shipped examples the demo adds).
Then --solve-before and --after each run `solve --json` on both projects made by --after (the
bench project over its parts that keep a grasp: a part with an empty FCGS is refused).
It prints one table row per parquet shard (fcgs/ and labels/ of every part of both projects):
the file, its sha256 under --before and under --after, and whether they are the same; then, per
project, whether `solve --json` of --solve-before (default --before) and of --after are equal,
with the timing fields (every key ending in "seconds") left out and the project folder written
as <project>. Exit 1 when anything differs. Not part of the test run (minutes per build).
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_addpart import EXAMPLE_PARTS, PART_NAMES, make_part  # noqa: E402


def gripdesign(python: str, *args, cwd=None) -> str:
    """Run that build's `gripdesign ARGS` (the console script beside its interpreter); its stdout."""
    exe = Path(python).parent / "gripdesign"
    env = dict(os.environ, GRIPDESIGN_PROGRESS="0", COLUMNS="200")
    r = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd)
    if r.returncode != 0:
        raise SystemExit(f"{exe} {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr[-3000:]}")
    return r.stdout


def shard_hashes(project: Path) -> dict[str, str]:
    """sha256 of every parquet shard of a project, by path relative to it."""
    return {str(f.relative_to(project)): hashlib.sha256(f.read_bytes()).hexdigest()
            for kind in ("fcgs", "labels") for f in sorted((project / kind).rglob("*.parquet"))}


def without_timing(value, project: Path):
    """``value`` (solve --json) without keys ending in "seconds", the project folder as <project>."""
    if isinstance(value, dict):
        return {k: without_timing(v, project) for k, v in value.items() if not k.endswith("seconds")}
    if isinstance(value, list):
        return [without_timing(v, project) for v in value]
    if isinstance(value, str):
        return value.replace(str(project), "<project>")
    return value


def bench_project(python: str, folder: Path, stls: dict[str, Path], contacts: int) -> Path:
    project = folder / "bench"
    gripdesign(python, "init", project)
    for name, stl in stls.items():
        gripdesign(python, "add-part", stl, "-p", project, "--name", name, "--contacts", contacts)
    return project


def demo_project(python: str, folder: Path) -> Path:
    gripdesign(python, "demo", "--out", folder / "demo", "--json")
    return folder / "demo" / "project"


def solve_json(python: str, project: Path) -> dict:
    """`solve --json` over the parts that keep a grasp (a part with an empty FCGS is refused), less timing."""
    rows = json.loads(gripdesign(python, "parts", "-p", project, "--json"))["parts"]
    names = ",".join(r["name"] for r in rows if r["n_grasps"])
    return without_timing(json.loads(gripdesign(python, "solve", "-p", project, "--parts", names, "--json")), project)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="interpreter of the build before (shards)")
    ap.add_argument("--solve-before", help="interpreter of the build before for solve --json (default --before)")
    ap.add_argument("--after", default=sys.executable, help="interpreter of the build after (default: this one)")
    ap.add_argument("--contacts", type=int, default=400)
    ap.add_argument("--parts", default=",".join(PART_NAMES + tuple(EXAMPLE_PARTS)))
    ap.add_argument("--tmp", default=None, help="folder for the projects (default: the system's)")
    ap.add_argument("--keep", action="store_true", help="keep the projects (their folder is printed)")
    a = ap.parse_args()
    solve_before = a.solve_before or a.before
    print(f"load {os.getloadavg()[0]:.2f}", flush=True)
    with contextlib.ExitStack() as stack:
        tmp = Path(tempfile.mkdtemp(dir=a.tmp, prefix="identity-"))
        if a.keep:
            print(f"projects in {tmp}", flush=True)
        else:
            stack.callback(shutil.rmtree, tmp, ignore_errors=True)
        stls = {}
        for name in a.parts.split(","):
            stls[name] = tmp / "parts" / f"{name}.stl"
            stls[name].parent.mkdir(exist_ok=True)
            make_part(name).export(str(stls[name]))
        shards, solves, projects = {}, {}, {}
        for label, python in (("before", a.before), ("after", a.after)):
            folder = tmp / label
            folder.mkdir()
            projects[label] = {"bench": bench_project(python, folder, stls, a.contacts),
                               "demo": demo_project(python, folder)}
            shards[label] = {f"{kind}/{f}": h for kind, p in projects[label].items()
                             for f, h in shard_hashes(p).items()}
            print(f"{label}: {len(shards[label])} shards (load {os.getloadavg()[0]:.2f})", flush=True)
        for label, python in (("before", solve_before), ("after", a.after)):
            solves[label] = {kind: solve_json(python, p) for kind, p in projects["after"].items()}
        names = sorted(set(shards["before"]) | set(shards["after"]))
        width = max(len(n) for n in names)
        print(f"{'file':<{width}}  {'sha256 before':<64}  {'sha256 after':<64}  same")
        differ = 0
        for n in names:
            b, f = shards["before"].get(n, "-"), shards["after"].get(n, "-")
            differ += b != f
            print(f"{n:<{width}}  {b:<64}  {f:<64}  {'yes' if b == f else 'NO'}")
        for kind in projects["after"]:
            same = solves["before"][kind] == solves["after"][kind]
            differ += not same
            n = len(solves["after"][kind]["designs"])
            print(f"solve --json on the {kind} project (after's): {'same' if same else 'DIFFERENT'} "
                  f"({n} designs, {len(solves['after'][kind]['partial'])} partial)")
            if not same:
                for label in ("before", "after"):
                    (Path.cwd() / f"identity-solve-{kind}-{label}.json").write_text(
                        json.dumps(solves[label][kind], indent=1, sort_keys=True))
        print(f"load {os.getloadavg()[0]:.2f}; {differ} difference(s)")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
