"""Link the FreeCAD addon (plugin/freecad) into the user's FreeCAD Mod folder.

``gripdesign freecad install`` creates ``<Mod>/GripDesign`` as a symbolic link
to this checkout's ``plugin/freecad`` folder, so FreeCAD loads the GripDesign
workbench at its next start; ``uninstall`` removes that link (only a link:
a real folder of that name is left alone, with an error).

The Mod folder FreeCAD 0.20+ reads (``FreeCAD.getUserAppDataDir() + "Mod"``):
- Linux: ``$XDG_DATA_HOME/FreeCAD/Mod``, default ``~/.local/share/FreeCAD/Mod``
  (0.20 ignores the legacy ``~/.FreeCAD``; FreeCAD 0.19 used ``~/.FreeCAD/Mod``:
  pass ``--mod-dir`` there)
- macOS: ``~/Library/Application Support/FreeCAD/Mod``
- Windows: ``%APPDATA%\\FreeCAD\\Mod`` (creating links may need developer mode)
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from gripdesign.engine.errors import GripError

LINK_NAME = "GripDesign"


def addon_dir() -> Path:
    """The addon folder shipped with gripdesign (holds package.xml, InitGui.py)."""
    return Path(__file__).resolve().parent / "freecad"


def default_mod_dir() -> Path:
    """FreeCAD's user Mod folder on this platform (see the module docstring)."""
    home = Path.home()
    if sys.platform == "darwin":
        return home / "Library" / "Application Support" / "FreeCAD" / "Mod"
    if sys.platform.startswith("win"):
        base = os.environ.get("APPDATA") or str(home / "AppData" / "Roaming")
        return Path(base) / "FreeCAD" / "Mod"
    data = os.environ.get("XDG_DATA_HOME") or str(home / ".local" / "share")
    return Path(data) / "FreeCAD" / "Mod"


def _link_path(mod_dir: str | os.PathLike | None) -> Path:
    base = Path(mod_dir).expanduser() if mod_dir is not None else default_mod_dir()
    if base.exists() and not base.is_dir():
        raise GripError("FreeCAD Mod folder is not a folder", path=base)
    return base.absolute() / LINK_NAME


def install(mod_dir: str | os.PathLike | None = None) -> Path:
    """Link <mod_dir>/GripDesign -> plugin/freecad; returns the link's path.

    Idempotent; an older GripDesign link is replaced.  A real file or folder
    named GripDesign there is an error (nothing is overwritten).
    """
    target = addon_dir()
    if not (target / "InitGui.py").is_file():
        raise GripError("the FreeCAD addon is missing from this installation", path=target)
    link = _link_path(mod_dir)
    if link.is_symlink():
        if link.resolve() == target:
            return link
        link.unlink()
    elif link.exists():
        raise GripError("exists and is not a link made by gripdesign; remove it first", path=link)
    try:
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(target, target_is_directory=True)
    except OSError as exc:
        raise GripError(f"cannot create the link: {exc.strerror or exc}", path=link) from None
    return link


def uninstall(mod_dir: str | os.PathLike | None = None) -> Path:
    """Remove the <mod_dir>/GripDesign link (if there); returns its path."""
    link = _link_path(mod_dir)
    if link.is_symlink():
        link.unlink()
    elif link.exists():
        raise GripError("is not a link made by gripdesign; not removing it", path=link)
    return link


def register(app) -> None:
    """Add the ``freecad`` sub-command group (install, uninstall) to a typer app."""
    import typer

    group = typer.Typer(help="Link the GripDesign workbench into FreeCAD (0.20+).", no_args_is_help=True)
    mod_opt = typer.Option(None, "--mod-dir", help="FreeCAD's user Mod folder (default: the platform's).")

    @group.command("install")
    def install_cmd(mod_dir: Path = mod_opt) -> None:
        """Link plugin/freecad into FreeCAD's Mod folder as GripDesign.

        Example:  gripdesign freecad install
        """
        link = _run(install, mod_dir)
        typer.echo(f"linked {link} -> {addon_dir()}")
        typer.echo("restart FreeCAD and pick the GripDesign workbench; if FreeCAD cannot find "
                   "gripdesign, set GripDesign > Set executable or GRIPDESIGN_EXE")

    @group.command("uninstall")
    def uninstall_cmd(mod_dir: Path = mod_opt) -> None:
        """Remove the GripDesign link from FreeCAD's Mod folder.

        Example:  gripdesign freecad uninstall
        """
        had = _run(lambda d: _link_path(d).is_symlink(), mod_dir)
        link = _run(uninstall, mod_dir)
        typer.echo(f"removed {link}" if had else f"nothing to remove: no link at {link}")

    app.add_typer(group, name="freecad")


def _run(fn, mod_dir):
    import typer

    try:
        return fn(mod_dir)
    except GripError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
