"""The one exception type that carries a message meant for the user."""


class RootscopeError(Exception):
    """A problem with the user's input or settings.

    The message names the file (where there is one) and the problem, in one line,
    so the CLI can print it as ``rootscope: error: <message>`` and exit with 2.
    """

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)
