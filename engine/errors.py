"""The one exception type a user mistake raises.

Every layer raises :class:`GripError` with a message that names the file (or
setting) and the problem in one line; the CLI prints it and exits with code 2.
Anything else escaping to the CLI is a bug.
"""
from __future__ import annotations


class GripError(Exception):
    """A user-facing error: bad input, bad settings, unknown names.

    ``str(err)`` is the one line shown to the user.
    """

    def __init__(self, message: str, path: object | None = None):
        self.path = None if path is None else str(path)
        text = f"{self.path}: {message}" if self.path else message
        super().__init__(text)

    def __reduce__(self):
        """Pickled as the same line and path (a check helper process sends it back)."""
        return _restore, (self.args[0] if self.args else "", self.path)


def _restore(text: str, path: str | None) -> GripError:
    """The GripError whose str() is text (it already names the path)."""
    err = GripError.__new__(GripError)
    Exception.__init__(err, text)
    err.path = path
    return err
