#!/usr/bin/env python3
"""TEST DOUBLE of the gripdesign CLI -- not gripdesign.

It only mimics the command-line contract the FreeCAD addon relies on
(init, add-part --json, solve --json, export), printing canned JSON and
writing canned files, so the addon's plumbing can be tested without the
engine.  tests/freecad/fc_roundtrip.py uses the real CLI instead.

Canned behaviour:
- every call is appended as one JSON line to $FAKE_GRIPDESIGN_LOG (if set);
- $FAKE_GRIPDESIGN_SLEEP=<seconds> makes every command take that long first,
  printing "working N%" lines on stderr (a long run, for the GUI progress);
- $FAKE_GRIPDESIGN_FAIL=<command> makes that command print
  ``error: <canned message>`` on stderr and exit 2, as the real CLI does;
- add-part reads the STL it is given and reports its facet count and
  bounding box (so tests can check what the addon sent);
- solve returns two designs over the parts added so far, design 1 buildable
  by palm3 (size 8) only, design 2 by no template;
- export writes finger_1..3.stl (boxes in the gripper frame), gripper.stl,
  gripper.usda and design.json whose per-part transform is canned_transform(i)
  and whose template is --template's (default centric3).
"""
import json
import math
import os
import struct
import sys
import time

FEATURES = {"gamma1": 1.1, "gamma2": 1.0, "d": 42.0, "phi1": 1.5, "phi2": 1.6,
            "phi3": 1.55, "theta1": 0.1, "theta2": -0.2, "theta3": 3.0}
FAIL_MESSAGES = {
    "init": "cannot create project: folder is a file",
    "add-part": "part mesh is open (12 boundary edges); pass --allow-open to accept it",
    "solve": "the project has no parts",
    "export": "unknown design id 99",
}


def canned_transform(i):
    """Rigid part->gripper transform for the i-th part (row-major 4x4, mm)."""
    a = 0.3 + 0.4 * i
    c, s = math.cos(a), math.sin(a)
    # rotation about x by a, then about z by a/2
    cz, sz = math.cos(a / 2), math.sin(a / 2)
    rx = [[1, 0, 0], [0, c, -s], [0, s, c]]
    rz = [[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]
    r = [[sum(rz[i][k] * rx[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    t = [10.0 + i, -5.0 * i, 60.0 + 2 * i]
    return [r[0] + [t[0]], r[1] + [t[1]], r[2] + [t[2]], [0.0, 0.0, 0.0, 1.0]]


def box_triangles(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    tris = []
    for a, b, c, d in quads:
        tris += [(v[a], v[b], v[c]), (v[a], v[c], v[d])]
    return tris


def write_ascii_stl(path, tris, name="finger"):
    with open(path, "w") as fh:
        fh.write("solid %s\n" % name)
        for t in tris:
            fh.write(" facet normal 0 0 0\n  outer loop\n")
            for p in t:
                fh.write("   vertex %r %r %r\n" % p)
            fh.write("  endloop\n endfacet\n")
        fh.write("endsolid %s\n" % name)


def finger_box(k):
    """Finger k (1..3) as an axis-aligned box in the gripper frame (mm)."""
    a = 2 * math.pi * (k - 1) / 3
    cx, cy = 30 * math.cos(a), 30 * math.sin(a)
    return (cx - 4, cy - 4, 0.0), (cx + 4, cy + 4, 50.0 + 5 * k)


def read_stl(path):
    """(facet count, [min xyz], [max xyz]) of a binary or ascii STL."""
    data = open(path, "rb").read()
    pts = []
    if len(data) >= 84:
        n = struct.unpack("<I", data[80:84])[0]
        if 84 + 50 * n == len(data):
            for i in range(n):
                vals = struct.unpack("<12f", data[84 + 50 * i:84 + 50 * i + 48])
                pts += [vals[3:6], vals[6:9], vals[9:12]]
            return n, bounds(pts)
    for line in data.decode("ascii", "replace").splitlines():
        words = line.split()
        if words[:1] == ["vertex"]:
            pts.append(tuple(float(w) for w in words[1:4]))
    return len(pts) // 3, bounds(pts)


def bounds(pts):
    if not pts:
        return [], []
    return [min(p[i] for p in pts) for i in range(3)], [max(p[i] for p in pts) for i in range(3)]


def fail(msg):
    sys.stderr.write("error: %s\n" % msg)
    sys.exit(2)


def option(args, *names, flag=False, default=None):
    for n in names:
        if n in args:
            i = args.index(n)
            if flag:
                del args[i]
                return True
            val = args[i + 1]
            del args[i:i + 2]
            return val
    return False if flag else default


def project_of(args):
    proj = option(args, "-p", "--project", default=os.getcwd())
    if not os.path.isfile(os.path.join(proj, "gripdesign.toml")):
        fail("not a gripdesign project: %s" % proj)
    return proj


def load_parts(proj):
    path = os.path.join(proj, "fake_parts.json")
    return json.load(open(path)) if os.path.exists(path) else []


def cmd_init(args):
    proj = args[0]
    os.makedirs(proj, exist_ok=True)
    with open(os.path.join(proj, "gripdesign.toml"), "w") as fh:
        fh.write("# written by the TEST DOUBLE tests/freecad/fake_gripdesign.py\n")
    print("created project %s" % proj)


def cmd_add_part(args):
    proj = project_of(args)
    name = option(args, "--name")
    contacts = option(args, "--contacts", default="400")
    as_json = option(args, "--json", flag=True)
    path = args[0]
    n, (lo, hi) = read_stl(path) if path.lower().endswith(".stl") else (0, ([], []))
    parts = [p for p in load_parts(proj) if p["name"] != name] + [{"name": name, "file": path}]
    json.dump(parts, open(os.path.join(proj, "fake_parts.json"), "w"))
    info = {"name": name, "n_faces": n, "bounds_min": lo, "bounds_max": hi,
            "n_contacts": int(contacts), "n_grasps": 100 + len(parts), "format": os.path.splitext(path)[1]}
    print(json.dumps(info) if as_json else "added %s" % name)


def cmd_solve(args):
    proj = project_of(args)
    option(args, "--json", flag=True)
    parts = load_parts(proj)
    if not parts:
        fail(FAIL_MESSAGES["solve"])
    designs = []
    for did, worst in ((1, 0.31), (2, 0.2)):
        rows = [{"part": p["name"], "grasp_id": 10 * did + i, "contacts": [i, i + 5, i + 9],
                 "q": worst + 0.05, "verified_q": worst + 0.01 * i} for i, p in enumerate(parts)]
        buildable = [{"template": "centric3", "size": None, "passed": False, "failed": ["closing_in_cone"],
                      "margin_deg": -20.0},
                     {"template": "palm3", "size": "8", "passed": did == 1, "failed": [] if did == 1 else
                      ["fingers_apart"], "margin_deg": 10.0}]
        designs.append({"id": did, "worst_q": worst, "features": dict(FEATURES, d=FEATURES["d"] + did),
                        "parts": rows, "buildable": buildable})
    print(json.dumps({"designs": designs, "partial": [], "cover": [], "templates": ["centric3", "palm3"]}))


def cmd_export(args):
    proj = project_of(args)
    out = option(args, "--out", default="export")
    template = option(args, "--template", "-t", default="centric3")
    did = int(args[0])
    if did not in (1, 2):
        fail("unknown design id %d" % did)
    if os.path.exists(out) and os.listdir(out):
        fail("output folder is not empty: %s" % out)
    os.makedirs(out, exist_ok=True)
    names, all_tris = [], []
    for k in (1, 2, 3):
        tris = box_triangles(*finger_box(k))
        write_ascii_stl(os.path.join(out, "finger_%d.stl" % k), tris)
        names.append("finger_%d.stl" % k)
        all_tris += tris
    write_ascii_stl(os.path.join(out, "gripper.stl"), all_tris, "gripper")
    with open(os.path.join(out, "gripper.usda"), "w") as fh:
        fh.write("#usda 1.0\n# TEST DOUBLE output\n")
    parts = [{"part": p["name"], "transform": canned_transform(i), "verified_q": 0.3 + 0.01 * i}
             for i, p in enumerate(load_parts(proj))]
    with open(os.path.join(out, "design.json"), "w") as fh:
        json.dump({"design_id": did, "parts": parts, "fingers": names, "test_double": True,
                   "template": {"name": template, "size": "8" if template == "palm3" else None}}, fh)
    print("exported design %d to %s" % (did, out))


def main(argv):
    log = os.environ.get("FAKE_GRIPDESIGN_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(json.dumps(argv) + "\n")
    if not argv:
        fail("missing command")
    cmd, args = argv[0], list(argv[1:])
    slow = float(os.environ.get("FAKE_GRIPDESIGN_SLEEP") or 0)
    for step in range(1, 11 if slow > 0 else 1):
        time.sleep(slow / 10)
        sys.stderr.write("working %d%%\n" % (10 * step))
        sys.stderr.flush()
    if os.environ.get("FAKE_GRIPDESIGN_FAIL") == cmd:
        fail(FAIL_MESSAGES.get(cmd, "canned failure"))
    table = {"init": cmd_init, "add-part": cmd_add_part, "solve": cmd_solve, "export": cmd_export}
    if cmd not in table:
        fail("no such command: %s" % cmd)
    table[cmd](args)


if __name__ == "__main__":
    main(sys.argv[1:])
