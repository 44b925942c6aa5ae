"""The FreeCAD addon (plugin/freecad), tested in real FreeCAD.

- install/uninstall of the Mod-folder link and the `freecad` CLI group: plain pytest;
- tests/freecad/fc_headless.py: the headless API in `freecadcmd`, against the
  TEST DOUBLE tests/freecad/fake_gripdesign.py;
- tests/freecad/fc_gui.py: the workbench commands in `xvfb-run freecad`, same double;
- tests/freecad/fc_roundtrip.py: three solids through the REAL gripdesign CLI.
The FreeCAD scripts are skipped only where freecadcmd is not installed.
Each runs with a private HOME holding the addon link, so the user's FreeCAD
settings are neither read nor changed.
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
import typer
from typer.testing import CliRunner

from gripdesign.engine.errors import GripError
from gripdesign.plugin import freecad_install

HERE = Path(__file__).resolve().parent / "freecad"
FREECADCMD = shutil.which("freecadcmd")
needs_freecad = pytest.mark.skipif(FREECADCMD is None, reason="FreeCAD not installed")
SCRIPT_TIMEOUT_S = 600


# ---------------------------------------------------------------- install / uninstall

def test_install_links_the_addon_and_uninstall_removes_it(tmp_path):
    mod = tmp_path / "Mod"
    link = freecad_install.install(mod)
    assert link == mod.absolute() / "GripDesign" and link.is_symlink()
    assert link.resolve() == freecad_install.addon_dir()
    assert (link / "InitGui.py").is_file() and (link / "package.xml").is_file()
    assert freecad_install.install(mod) == link  # idempotent
    assert freecad_install.uninstall(mod) == link and not link.exists() and not link.is_symlink()
    assert freecad_install.uninstall(mod) == link  # nothing left: still fine


def test_install_replaces_a_stale_link_but_never_a_real_folder(tmp_path):
    mod = tmp_path / "Mod"
    mod.mkdir()
    (mod / "GripDesign").symlink_to(tmp_path / "old-checkout")
    link = freecad_install.install(mod)
    assert link.resolve() == freecad_install.addon_dir()
    link.unlink()
    (mod / "GripDesign").mkdir()
    with pytest.raises(GripError, match="exists and is not a link"):
        freecad_install.install(mod)
    with pytest.raises(GripError, match="not a link made by gripdesign"):
        freecad_install.uninstall(mod)
    assert (mod / "GripDesign").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(GripError, match="not a folder"):
        freecad_install.install(tmp_path / "file")


def test_default_mod_dir_is_freecads_user_data_mod(monkeypatch, tmp_path):
    if not sys.platform.startswith("linux"):
        pytest.fail("this check is written for Linux paths")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert freecad_install.default_mod_dir() == tmp_path / "xdg" / "FreeCAD" / "Mod"
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert freecad_install.default_mod_dir() == tmp_path / ".local" / "share" / "FreeCAD" / "Mod"


def test_cli_group_prints_where(tmp_path):
    app = typer.Typer()
    freecad_install.register(app)

    @app.command()
    def other():  # a second command keeps `freecad` a sub-command, as in the real CLI
        pass

    cli = CliRunner()
    mod = tmp_path / "Mod"
    res = cli.invoke(app, ["freecad", "install", "--mod-dir", str(mod)])
    assert res.exit_code == 0, res.output
    assert str(mod / "GripDesign") in res.output and str(freecad_install.addon_dir()) in res.output
    res = cli.invoke(app, ["freecad", "uninstall", "--mod-dir", str(mod)])
    assert res.exit_code == 0 and f"removed {mod / 'GripDesign'}" in res.output
    res = cli.invoke(app, ["freecad", "uninstall", "--mod-dir", str(mod)])
    assert res.exit_code == 0 and "nothing to remove" in res.output
    (mod / "GripDesign").mkdir()
    res = cli.invoke(app, ["freecad", "install", "--mod-dir", str(mod)])
    assert res.exit_code == 2 and "error:" in res.output and "exists and is not a link" in res.output


# ---------------------------------------------------------------- inside FreeCAD

@pytest.fixture
def fc_env(tmp_path):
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


def run_script(argv, env):
    """Run a tests/freecad script; fail with every failing check's traceback."""
    result = Path(env["FC_TEST_RESULT"])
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


@needs_freecad
def test_headless_api_in_freecadcmd(fc_env):
    checks = run_script([FREECADCMD, str(HERE / "fc_headless.py")], fc_env)
    assert len(checks) >= 13


@needs_freecad
def test_workbench_commands_in_the_gui(fc_env):
    xvfb = shutil.which("xvfb-run")
    assert xvfb, "xvfb-run is missing: install the Debian packages xvfb and xauth"
    freecad = shutil.which("freecad") or shutil.which("FreeCAD")
    assert freecad, "freecadcmd is installed but the FreeCAD GUI (freecad) is not"
    checks = run_script([xvfb, "-a", freecad, str(HERE / "fc_gui.py")], fc_env)
    assert len(checks) >= 9


def real_gripdesign():
    beside = Path(sys.executable).with_name("gripdesign")
    found = str(beside) if beside.is_file() else shutil.which("gripdesign")
    assert found, "the gripdesign console script is not installed (pip install -e .)"
    return found


@needs_freecad
def test_round_trip_through_the_real_cli(fc_env):
    fc_env.update(GRIPDESIGN_EXE=real_gripdesign(), FC_RT_CONTACTS="60")
    run_script([FREECADCMD, str(HERE / "fc_roundtrip.py")], fc_env)
