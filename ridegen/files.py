"""Reading inputs and writing outputs safely.

Inputs are decoded as UTF-8 with a positioned error for anything else; outputs are written
to a temporary file beside the target and renamed, so an interrupted run never leaves a
half-written model behind.
"""

from __future__ import annotations

import contextlib
import os
import stat
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ridegen.errors import RidegenError, SourceText


def read_source(path: str | os.PathLike[str], what: str = "file") -> SourceText:
    """Read a text input; '-' is standard input."""
    name = str(path)
    if name == "-":
        data = sys.stdin.buffer.read()
        name = "<stdin>"
    else:
        try:
            data = Path(path).read_bytes()
        except FileNotFoundError:
            raise RidegenError(f"{what} '{name}' does not exist") from None
        except IsADirectoryError:
            raise RidegenError(f"{what} '{name}' is a directory, expected a file") from None
        except PermissionError:
            raise RidegenError(f"{what} '{name}' cannot be read: permission denied") from None
        except OSError as e:
            raise RidegenError(f"{what} '{name}' cannot be read: {e.strerror}") from None
    return decode_source(data, name, what)


def decode_source(data: bytes, name: str, what: str = "file") -> SourceText:
    """Decode UTF-8 (with or without BOM); refuse binary data and other encodings."""
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        column = nul - (data.rfind(b"\n", 0, nul) + 1) + 1
        raise RidegenError(
            f"{what} contains binary data (a NUL byte), expected text",
            file=name,
            line=line,
            column=column,
        )
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise RidegenError(
            f"{what} is not valid UTF-8 text (byte 0x{data[e.start]:02x})",
            file=name,
            line=line,
            column=column,
            hint="save the file as UTF-8",
        ) from None
    return SourceText(text, name)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write text to path through a temporary file and a rename; '-' is standard output."""
    with open_atomic(path) as handle:
        handle.write(text)


def check_writable(path: str | os.PathLike[str]) -> None:
    """Refuse an output that :func:`open_atomic` would refuse, before the work that fills it."""
    if str(path) != "-":
        _destination(path)


def _destination(path: str | os.PathLike[str]) -> tuple[Path, Path, os.stat_result | None]:
    """The path, the file it names (through symbolic links), and what exists there (None if
    nothing); a folder or a missing one refused."""
    target = Path(path)
    if target.is_dir() or str(path).endswith(("/", os.sep)):
        raise RidegenError(f"cannot write '{path}': it names a folder, not a file")
    try:
        existing = os.stat(target)
    except FileNotFoundError:
        existing = None
    except OSError as e:
        raise RidegenError(f"cannot write '{target}': {e.strerror}") from None
    real = Path(os.path.realpath(target))
    if (existing is None or stat.S_ISREG(existing.st_mode)) and not real.parent.is_dir():
        folder = real.parent if target.is_symlink() else target.parent
        raise RidegenError(f"cannot write '{target}': folder '{folder}' does not exist")
    return target, real, existing


@contextlib.contextmanager
def open_atomic(path: str | os.PathLike[str]) -> Iterator[IO[str]]:
    """A text handle whose content replaces path only when the block completes.

    A symbolic link stays and its file is replaced, keeping the file's permissions. A path
    that is not a regular file (a device such as /dev/null, a named pipe, bash's ``>(...)``)
    is written in place, as a shell redirection would: replacing it would delete it.
    """
    if str(path) == "-":
        yield sys.stdout
        sys.stdout.flush()
        return
    target, real, existing = _destination(path)
    if existing is not None and not stat.S_ISREG(existing.st_mode):
        try:
            special = open(target, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
        except OSError as e:
            raise RidegenError(f"cannot write '{target}': {e.strerror}") from None
        with special:
            yield special
        return
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=real.parent)
    except OSError as e:
        raise RidegenError(f"cannot write '{target}': {e.strerror}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            yield handle
        mode = stat.S_IMODE(existing.st_mode) if existing is not None else 0o666 & ~_umask()
        os.chmod(temporary, mode)
        try:
            os.replace(temporary, real)
        except OSError as e:
            raise RidegenError(f"cannot write '{target}': {e.strerror}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def comment_text(text: str) -> str:
    """Text safe inside a ``//`` comment: nothing in it may end the line (a file name with a
    line break must not become PRISM code)."""
    return "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in text)
