"""Find the ``gripdesign`` executable and run it as a subprocess.

The addon talks to gripdesign only through its command-line interface (files
in, JSON out), because FreeCAD's Python and numpy are not the project's.

Where the executable comes from, first match wins:
1. the FreeCAD preference ``User parameter:BaseApp/Preferences/Mod/GripDesign``,
   key ``Executable`` (a path; set it with GripDesign > Set executable),
2. the environment variable ``GRIPDESIGN_EXE`` (a path),
3. ``gripdesign`` on ``PATH``.

A runner is any object with ``run(argv, label) -> Completed``; the headless
API uses :class:`SubprocessRunner`, the GUI a QProcess runner with a progress
dialog (``GripDesign.progress``).  Failures become :class:`GripDesignError`
carrying the CLI's own one-line ``error: ...`` message.
"""
import json
import os
import re
import shutil
import subprocess

from GripDesign import PARAM_PATH, GripDesignError

ENV_VAR = "GRIPDESIGN_EXE"
PREF_KEY = "Executable"

MISSING_HINT = (
    "set it in FreeCAD (GripDesign > Set executable, stored as preference "
    + PARAM_PATH + " key " + PREF_KEY + "), or set the environment variable "
    + ENV_VAR + ", or put gripdesign on PATH (pip install gripdesign)"
)


class Completed:
    """Outcome of one CLI run: argv, return code, stdout and stderr (text)."""

    def __init__(self, argv, returncode, stdout, stderr):
        self.argv = list(argv)
        self.returncode = returncode
        self.stdout = stdout
        self.stderr = stderr


def preferences():
    """The addon's FreeCAD parameter group (ParameterGrp)."""
    import FreeCAD

    return FreeCAD.ParamGet(PARAM_PATH)


def _usable(path):
    return os.path.isfile(path) and os.access(path, os.X_OK)


def find_executable():
    """Absolute path of the gripdesign executable, or GripDesignError.

    Order: FreeCAD preference, then $GRIPDESIGN_EXE, then PATH.  A preference
    or variable naming a file that does not exist (or is not executable) is an
    error naming where it came from, not a silent fall-through.
    """
    configured = [
        ("FreeCAD preference " + PARAM_PATH + " key " + PREF_KEY,
         preferences().GetString(PREF_KEY, "").strip()),
        ("environment variable " + ENV_VAR, os.environ.get(ENV_VAR, "").strip()),
    ]
    for origin, value in configured:
        if not value:
            continue
        path = os.path.abspath(os.path.expanduser(value))
        if not _usable(path):
            raise GripDesignError(
                "gripdesign executable '%s' (from %s) does not exist or is not executable" % (value, origin))
        return path
    found = shutil.which("gripdesign")
    if found is None:
        raise GripDesignError("gripdesign executable not found: " + MISSING_HINT)
    return os.path.abspath(found)


_BOX = re.compile("[\u2500-\u257f]")  # rich's box drawing around click usage errors


def error_line(completed):
    """The one line explaining a failed run.

    The CLI's own ``error: ...`` line if there is one; else a click usage
    error (the text in rich's "Error" box); else the last line of stderr.
    """
    lines = [_BOX.sub("", ln).strip() for ln in (completed.stderr or "").splitlines()]
    lines = [ln for ln in lines if ln]
    for ln in lines:
        if ln.lower().startswith("error:"):
            return ln[len("error:"):].strip()
    if any(ln.startswith("Usage:") for ln in lines):
        text = [ln for ln in lines if not ln.startswith(("Usage:", "Try '")) and ln != "Error"]
        if text:
            return " ".join(text)
    if lines:
        return lines[-1]
    return "exited with code %d and no message" % completed.returncode


def check(completed, what):
    """Raise GripDesignError('<what>: <error line>') unless the run succeeded."""
    if completed.returncode != 0:
        raise GripDesignError("%s failed: %s" % (what, error_line(completed)))
    return completed


def parse_json(completed, what):
    """The single JSON document printed on stdout by ``gripdesign ... --json``."""
    text = (completed.stdout or "").strip()
    try:
        return json.loads(text)
    except ValueError:
        # tolerate chatter before the document: take the text from the first brace
        start = min((i for i in (text.find("{"), text.find("[")) if i >= 0), default=-1)
        if start > 0:
            try:
                return json.loads(text[start:])
            except ValueError:
                pass
    raise GripDesignError("%s printed no JSON (stdout: %r)" % (what, text[:200]))


class SubprocessRunner:
    """Blocking runner for scripts and freecadcmd (no GUI)."""

    def __init__(self, timeout=None):
        self.timeout = timeout

    def run(self, argv, label=""):
        try:
            proc = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  stdin=subprocess.DEVNULL, text=True, timeout=self.timeout)
        except FileNotFoundError:
            raise GripDesignError("cannot start '%s': file not found" % argv[0]) from None
        except PermissionError:
            raise GripDesignError("cannot start '%s': permission denied" % argv[0]) from None
        except subprocess.TimeoutExpired:
            raise GripDesignError("%s took longer than %s s and was stopped"
                                  % (label or argv[1], self.timeout)) from None
        return Completed(argv, proc.returncode, proc.stdout, proc.stderr)


def run_cli(args, label="", runner=None):
    """Run ``gripdesign <args>``; return the successful Completed or raise GripDesignError."""
    argv = [find_executable()] + [str(a) for a in args]
    runner = runner or SubprocessRunner()
    what = "gripdesign " + str(args[0]) if args else "gripdesign"
    return check(runner.run(argv, label or what), what)
