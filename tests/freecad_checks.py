"""Running the tests/freecad scripts inside real FreeCAD, for tests/test_freecad.py and tests/test_demo.py.

``freecad_env`` gives a script a private HOME (the addon linked into its Mod folder, so the
user's FreeCAD settings are neither read nor changed) and the fake CLI; ``run_script`` runs
it (freecadcmd, or the GUI under xvfb-run: ``gui_argv``) and fails with every failing
check's traceback; ``check_step_files`` reads the STEP files a script exported back with
cascadio, as another CAD would read them.
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from gripdesign.plugin import freecad_install

HERE = Path(__file__).resolve().parent / "freecad"
FREECADCMD = shutil.which("freecadcmd")
needs_freecad = pytest.mark.skipif(FREECADCMD is None, reason="FreeCAD not installed")
SCRIPT_TIMEOUT_S = 600
STEP_VOLUME_TOL = 1e-3  # relative: a solid read back from STEP (tessellated by cascadio) vs FreeCAD's volume


def freecad_env(tmp_path: Path) -> dict:
    """Environment for a FreeCAD script: private HOME with the addon linked, the fake CLI."""
    home = tmp_path / "home"
    freecad_install.install(home / ".local" / "share" / "FreeCAD" / "Mod")
    fake = tmp_path / "bin" / "gripdesign-fake"
    fake.parent.mkdir()
    shutil.copy(HERE / "fake_gripdesign.py", fake)
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    (tmp_path / "work").mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("XDG_", "FAKE_GRIPDESIGN_", "GRIPDESIGN_"))}
    env.update(HOME=str(home), GRIPDESIGN_EXE=str(fake), FAKE_GRIPDESIGN_LOG=str(tmp_path / "fake.log"),
               FC_TEST_DIR=str(HERE), FC_TEST_WORK=str(tmp_path / "work"),
               FC_TEST_RESULT=str(tmp_path / "result.json"), QTWEBENGINE_CHROMIUM_FLAGS="--no-sandbox",
               GRIPDESIGN_PROGRESS="0")
    return env


def gui_argv(script: str) -> list[str]:
    """The command line that runs tests/freecad/<script> in the FreeCAD GUI under Xvfb."""
    xvfb = shutil.which("xvfb-run")
    assert xvfb, "xvfb-run is missing: install the Debian packages xvfb and xauth"
    freecad = shutil.which("freecad") or shutil.which("FreeCAD")
    assert freecad, "freecadcmd is installed but the FreeCAD GUI (freecad) is not"
    return [xvfb, "-a", "-s", "-screen 0 1600x1000x24", freecad, str(HERE / script)]


def real_gripdesign() -> str:
    beside = Path(sys.executable).with_name("gripdesign")
    found = str(beside) if beside.is_file() else shutil.which("gripdesign")
    assert found, "the gripdesign console script is not installed (pip install -e .)"
    return found


def run_script(argv, env):
    """Run a tests/freecad script; fail with every failing check's traceback."""
    result = Path(env["FC_TEST_RESULT"])
    result.unlink(missing_ok=True)
    proc = subprocess.run(argv, env=env, cwd=env["FC_TEST_WORK"], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, errors="replace", timeout=SCRIPT_TIMEOUT_S)
    if not result.exists():
        pytest.fail(f"{argv[-1]} wrote no results (exit {proc.returncode}):\n{proc.stdout[-4000:]}")
    checks = json.loads(result.read_text())
    failed = [c for c in checks if not c["ok"]]
    assert not failed, "\n".join(f"FAILED {c['name']}\n{c['detail']}" for c in failed)
    assert proc.returncode == 0, proc.stdout[-4000:]
    assert checks, "no checks ran"
    return checks


def check_step_files(work: Path, tmp: Path) -> int:
    """Read back every STEP file a script listed (work/step_files.jsonl) with cascadio: as
    many closed solids as FreeCAD wrote (closed up to 1 um), each of the same volume within
    STEP_VOLUME_TOL.
    Returns how many files were read."""
    import cascadio  # a dependency of gripdesign (STEP parts)
    import trimesh

    listed = work / "step_files.jsonl"
    rows = [json.loads(line) for line in listed.read_text().splitlines()] if listed.exists() else []
    for i, row in enumerate(rows):
        glb = tmp / f"step_{i}.glb"
        cascadio.step_to_glb(row["path"], str(glb), tol_linear=0.01, tol_angular=0.1)
        meshes = trimesh.load(glb).dump()
        for mesh in meshes:
            # cascadio splits a solid per B-rep face: its vertices are merged again, within 1 um (the
            # file is in metres), and the triangles a boolean's micron-long sliver edge leaves with no
            # area are dropped; the volume below is still checked against FreeCAD's to 0.1 %
            mesh.merge_vertices(digits_vertex=6)
            mesh.update_faces(mesh.nondegenerate_faces())
            mesh.remove_unreferenced_vertices()
        assert all(m.is_watertight for m in meshes), row["path"]
        got = sorted(m.volume * 1e9 for m in meshes)  # cascadio reads STEP in metres
        assert len(got) == len(row["volumes"]), (row["path"], got, row["volumes"])
        for g, w in zip(got, row["volumes"]):
            assert g == pytest.approx(w, rel=STEP_VOLUME_TOL), (row["path"], got, row["volumes"])
    return len(rows)


def demo_in_freecad(project, tmp: Path, gui: bool, shot=None, simulated=False) -> list:
    """Run tests/freecad/fc_demo.py (the demo's best design around the handset) on a demo
    project with the real CLI, headless or in the GUI (writing the screenshot to `shot`, else
    into tmp); `simulated`: the demo ran its physics check, so the group must carry it.
    Returns its checks after reading its STEP export back. To write the pictures of
    docs/freecad.md:  python -c "import sys; sys.path.insert(0, 'tests'); import freecad_checks as f;
    f.demo_in_freecad('/tmp/demo/project', f.Path('/tmp/fc'), True, 'docs/freecad_demo.png')"
    """
    from gripdesign.workflows.demo import example_file

    env = freecad_env(Path(tmp))
    env.update(GRIPDESIGN_EXE=real_gripdesign(), FC_DEMO_PROJECT=str(project),
               FC_DEMO_HANDSET=str(example_file("phone_handset.stl")), FC_DEMO_SIMULATED="1" if simulated else "0")
    if shot is not None:
        env["FC_DEMO_SHOT"] = str(Path(shot).absolute())
    checks = run_script(gui_argv("fc_demo.py") if gui else [FREECADCMD, str(HERE / "fc_demo.py")], env)
    assert check_step_files(Path(tmp) / "work", Path(tmp)) == 1
    return checks
