"""Reading a user's text file (scenario, sweep, port map, Modelica model) with located errors."""
from __future__ import annotations

from pathlib import Path

from .errors import DeltaCosimError, one_line


def read_utf8(path: str | Path, what: str, error: type[DeltaCosimError]) -> str:
    """The text of ``path``, a ``what`` file (e.g. "scenario"), decoded as UTF-8.

    Raises
    ------
    error
        One line: the file is missing, cannot be read (permissions, a folder), or is not UTF-8 (naming
        the line of the first bad byte).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: {what} file not found; check the path") from None
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} file ({exc.strerror or one_line(exc)}); check that it is"
                    " a file you may read") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}:{line}: the {what} file is not UTF-8 text (byte 0x{data[exc.start]:02x});"
                    " save it as UTF-8") from None
