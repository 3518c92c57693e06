"""One exception type for bad user input, rendered by the CLI as a single line."""

from __future__ import annotations


class InputError(Exception):
    """Bad input: a malformed file, an unknown key or command, a value out of range.

    The message names the file (and line or key where known) and what was expected.
    The CLI prints it as one line and exits with status 2, never with a traceback.
    """

    def __init__(self, message: str, *, source: str | None = None,
                 line: int | None = None, key: str | None = None):
        self.message = message
        self.source = source
        self.line = line
        self.key = key
        where = []
        if source is not None:
            where.append(_printable(str(source)) + (f":{line}" if line is not None else ""))
        if key is not None:
            where.append(f"key '{_printable(str(key))}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


def _printable(text: str) -> str:
    """``text`` with control characters escaped, so the message stays one line."""
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


class SourceError(InputError):
    """A telemetry source that cannot be read: truncated, corrupt, unreachable, silent."""
