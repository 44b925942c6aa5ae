"""QProcess runner for the GUI: the CLI runs while FreeCAD stays responsive.

``QtRunner().run(argv, label)`` starts the process with QProcess, shows a
window-modal progress dialog (busy indicator, or a percentage when the CLI's
output shows one, the last output line and the elapsed seconds) and spins a
local Qt event loop until the process ends, so the GUI repaints and Cancel
works.  It returns the same ``runner.Completed`` as the headless runner.
Import only when FreeCAD.GuiUp.
"""
import re
import time

import FreeCADGui as Gui
from PySide import QtCore, QtGui

from GripDesign import GripDesignError
from GripDesign.runner import Completed

_PERCENT = re.compile(r"(\d{1,3})(?:\.\d+)?\s*%")
_COUNT = re.compile(r"\b([\d,]+)\s*/\s*([\d,]+)\b")  # rich's "done/total" column
_TICK_MS = 200


def _percent(line):
    """0..100 from an output line showing 'NN%' or 'done/total', else None."""
    match = _PERCENT.search(line)
    if match:
        return min(100, int(match.group(1)))
    match = _COUNT.search(line)
    if match:
        done, total = (int(g.replace(",", "")) for g in match.groups())
        if total > 0 and done <= total:
            return int(100 * done / total)
    return None


class QtRunner:
    """Runs gripdesign in a QProcess behind a progress dialog (GUI only)."""

    def __init__(self, parent=None):
        self.parent = parent or Gui.getMainWindow()
        self.dialog = None  # the live QProgressDialog while a run is going (tests look at it)

    def run(self, argv, label=""):
        run = _Run(argv, label or " ".join(argv[1:2]), self.parent)
        self.dialog = run.dialog
        try:
            return run.wait()
        finally:
            self.dialog = None
            run.dialog.close()
            run.dialog.deleteLater()


class _Run:
    def __init__(self, argv, label, parent):
        self.argv, self.label = list(argv), label
        self.out, self.err = [], []
        self.last_line, self.cancelled, self.failed_to_start = "", False, False
        self.started = time.monotonic()
        self.proc = QtCore.QProcess()
        self.proc.setProgram(self.argv[0])
        self.proc.setArguments(self.argv[1:])
        self.loop = QtCore.QEventLoop()
        self.dialog = QtGui.QProgressDialog(label, "Cancel", 0, 0, parent)
        self.dialog.setWindowTitle("GripDesign")
        self.dialog.setWindowModality(QtCore.Qt.WindowModal)
        self.dialog.setMinimumDuration(0)
        self.dialog.setAutoClose(False)
        self.dialog.setAutoReset(False)
        self.timer = QtCore.QTimer()
        self.timer.setInterval(_TICK_MS)
        self._connect()

    def _connect(self):
        self.proc.readyReadStandardOutput.connect(self._read_out)
        self.proc.readyReadStandardError.connect(self._read_err)
        self.proc.finished.connect(self._finished)
        self.proc.errorOccurred.connect(self._error)
        self.dialog.canceled.connect(self._cancel)
        self.timer.timeout.connect(self._tick)

    def _read_out(self):
        self._take(bytes(self.proc.readAllStandardOutput()).decode("utf-8", "replace"), self.out)

    def _read_err(self):
        self._take(bytes(self.proc.readAllStandardError()).decode("utf-8", "replace"), self.err)

    def _take(self, text, sink):
        sink.append(text)
        lines = [ln.strip() for ln in re.split(r"[\r\n]+", text) if ln.strip()]
        if lines:
            self.last_line = lines[-1][:120]
            percent = _percent(self.last_line)
            if percent is not None:
                self.dialog.setRange(0, 100)
                self.dialog.setValue(percent)

    def _tick(self):
        elapsed = time.monotonic() - self.started
        text = "%s\n%s\n%.0f s" % (self.label, self.last_line, elapsed)
        self.dialog.setLabelText(text)
        Gui.getMainWindow().statusBar().showMessage("GripDesign: %s (%.0f s)" % (self.label, elapsed))

    def _finished(self, *args):
        self.loop.quit()

    def _error(self, error):
        if error == QtCore.QProcess.FailedToStart:
            self.failed_to_start = True
            self.loop.quit()

    def _cancel(self):
        self.cancelled = True
        self.proc.kill()

    def wait(self):
        self.dialog.show()
        self.timer.start()
        self.proc.start()
        if not self.failed_to_start and self.proc.state() != QtCore.QProcess.NotRunning:
            self.loop.exec_()
        self.timer.stop()
        Gui.getMainWindow().statusBar().clearMessage()
        if self.failed_to_start:
            raise GripDesignError("cannot start '%s': %s" % (self.argv[0], self.proc.errorString()))
        self.proc.waitForFinished(5000)
        self._read_out()
        self._read_err()
        if self.cancelled:
            raise GripDesignError("%s: cancelled" % self.label)
        normal = self.proc.exitStatus() == QtCore.QProcess.NormalExit
        code = self.proc.exitCode() if normal else -1
        return Completed(self.argv, code, "".join(self.out), "".join(self.err))
