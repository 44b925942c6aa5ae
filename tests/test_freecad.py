"""The FreeCAD addon (plugin/freecad), tested in real FreeCAD.

- install/uninstall of the Mod-folder link and the `freecad` CLI group: plain pytest;
- tests/freecad/fc_headless.py: the headless API in `freecadcmd`, against the
  TEST DOUBLE tests/freecad/fake_gripdesign.py;
- tests/freecad/fc_gui.py: the workbench commands in `xvfb-run freecad`, same double;
- tests/freecad/fc_roundtrip.py: three solids through the REAL gripdesign CLI.
A STEP file a script exports (listed in <work>/step_files.jsonl with its solids' FreeCAD
volumes) is read back here with cascadio, as another CAD would read it.
The FreeCAD scripts are skipped only where freecadcmd is not installed.
Each runs with a private HOME holding the addon link, so the user's FreeCAD
settings are neither read nor changed.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from freecad_checks import (FREECADCMD, HERE, check_step_files, freecad_env, gui_argv, needs_freecad,
                            real_gripdesign, run_script)
from gripdesign.engine.errors import GripError
from gripdesign.plugin import freecad_install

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
    return freecad_env(tmp_path)


@needs_freecad
def test_headless_api_in_freecadcmd(fc_env, tmp_path):
    checks = run_script([FREECADCMD, str(HERE / "fc_headless.py")], fc_env)
    assert len(checks) >= 16
    assert check_step_files(Path(fc_env["FC_TEST_WORK"]), tmp_path) == 1


@needs_freecad
def test_workbench_commands_in_the_gui(fc_env, tmp_path):
    checks = run_script(gui_argv("fc_gui.py"), fc_env)
    assert len(checks) >= 12
    assert check_step_files(Path(fc_env["FC_TEST_WORK"]), tmp_path) == 1  # File > Export of a design group
    assert (Path(fc_env["FC_TEST_WORK"]) / "gui_insert.png").stat().st_size > 1000  # the screenshot it checked


@needs_freecad
def test_round_trip_through_the_real_cli(fc_env, tmp_path):
    fc_env.update(GRIPDESIGN_EXE=real_gripdesign(), FC_RT_CONTACTS="60")
    run_script([FREECADCMD, str(HERE / "fc_roundtrip.py")], fc_env)
    assert check_step_files(Path(fc_env["FC_TEST_WORK"]), tmp_path) == 3
