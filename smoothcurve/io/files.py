"""Files in and out: inputs read with errors that name the file, outputs checked before any work
(preflight) and written whole or not at all (atomic).

No physics here, and no JAX: the CLI calls these before it compiles anything.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .._core.names import one_line


class FileError(ValueError):
    """A file that cannot be read or written; the one-line message names it."""


def show_path(path) -> str:
    """A path for a message: as it is, or quoted (whole) where it holds a line break or a NUL."""
    text = str(path)
    return text if text.isprintable() else repr(text)


def read_text(path, what: str = "file") -> str:
    """The text of a UTF-8 file (whatever the locale; universal newlines).

    A missing, unreadable or undecodable file is a one-line :class:`FileError` that names it.
    """
    path = Path(path)
    shown = show_path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileError(f"{shown}: no such file") from None
    except IsADirectoryError:
        raise FileError(f"{shown}: is a folder, not a {what}") from None
    except PermissionError:
        raise FileError(f"{shown}: permission denied (cannot read the {what})") from None
    except OSError as err:  # a link loop, a parent that is a file, a name too long, ...
        reason = one_line(err.strerror or err)
        raise FileError(f"{shown}: cannot read the {what} ({reason})") from None
    except ValueError as err:  # a NUL byte in the path
        raise FileError(f"{shown}: cannot read the {what} ({one_line(err)})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise FileError(
            f"{shown}: not UTF-8 text (byte 0x{raw[err.start]:02x} at position {err.start}); "
            f"save the {what} as UTF-8"
        ) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def check_writable(path, option: str) -> Path:
    """Refuse, before any work, an output path that could not be written.

    The folder must exist and be writable, and the path must not be a folder itself.
    """
    path = Path(path)
    folder = path.parent
    if path.is_dir():
        raise FileError(f"{option} {path}: is a folder, give a file name")
    if not folder.is_dir():
        raise FileError(f"{option} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise FileError(f"{option} {path}: the folder {folder} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise FileError(f"{option} {path}: the file exists and is not writable")
    return path


@contextlib.contextmanager
def atomic_path(path):
    """A temporary path in the same folder, renamed onto ``path`` when the block succeeds.

    On any exception (KeyboardInterrupt included) the temporary file is removed, so ``path`` is
    either the complete new file or untouched. The temporary name keeps the suffix, so writers
    that pick a format from it (matplotlib's ``savefig``) still do.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; the result is an ordinary file
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)


EXAMPLES = (
    "on_the_rod",
    "behind_obstacle",
    "three_modules",
    "wall_and_post",
)  # problem files shipped in examples/; the first is the default


def example_path(name: str = EXAMPLES[0]) -> Path:
    """Path of a problem file shipped with the package."""
    return Path(__file__).parents[1] / "examples" / f"{name}.toml"
