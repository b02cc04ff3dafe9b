"""Writing files so that a reader never sees a half-written one."""

from __future__ import annotations

import errno
import hashlib
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "apply_umask",
    "atomic_write",
    "check_output_file",
    "check_output_folder",
    "sha256_bytes",
    "sha256_file",
]

_UMASK_LOCK = threading.Lock()


def sha256_file(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file's content as hex, read in blocks (the one file hash of pdgc)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_bytes(data: bytes) -> str:
    """The SHA-256 of ``data`` as hex: what :func:`sha256_file` gives once it is saved."""
    return hashlib.sha256(data).hexdigest()


def _umask() -> int:
    with _UMASK_LOCK:  # reading the umask means setting it: keep other threads out meanwhile
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def apply_umask(path: str | os.PathLike[str], folder: bool = False) -> None:
    """Give ``path`` the mode a plain ``open`` (or ``mkdir``) would: 0666 (0777) less the umask.

    The temporary-file functions create 0600 files and 0700 folders, whatever the umask.
    """
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], object]) -> None:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then move it onto
    ``path`` in one rename; on any error the temporary file is removed. The file gets
    the umask's mode, and an error names ``path``, not the temporary file."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise IsADirectoryError(errno.EISDIR, "not a regular file", str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise OSError(err.errno, f"cannot write here ({err.strerror})", str(path)) from None
    os.close(fd)
    try:
        apply_umask(tmp)
        write(Path(tmp))
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        if err.filename is not None and Path(err.filename).name.endswith(".tmp"):
            raise OSError(err.errno, err.strerror, str(path)) from None
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_output_file(path: str | os.PathLike[str], option: str = "output") -> None:
    """Refuse, before any work, an output file that cannot be written: a folder, a device or
    other non-regular file, a missing or unwritable folder. Messages name ``path`` as given."""
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{option} {str(path)!r} is a folder; give a file name")
    if p.exists() and not p.is_file():
        raise ValueError(f"{option} {str(path)!r} is not a regular file")
    folder = p.resolve().parent
    if not folder.is_dir():
        above = folder
        while not above.exists():
            above = above.parent
        if not above.is_dir():  # a file where the path needs a folder
            raise NotADirectoryError(f"{str(above)!r} is a file, not a folder (for {option} {str(path)!r})")
        raise FileNotFoundError(f"folder {str(folder)!r} does not exist (for {option} {str(path)!r})")
    _probe(folder, option, path)


def check_output_folder(path: str | os.PathLike[str], option: str = "output") -> None:
    """Refuse, before any work, an output folder that cannot be made or written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise NotADirectoryError(f"{option} {str(path)!r} exists and is not a folder")
    existing = p.resolve()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise NotADirectoryError(f"{option} {str(path)!r}: {str(existing)!r} is not a folder")
    _probe(existing, option, path)


def _probe(folder: Path, option: str, path: str | os.PathLike[str]) -> None:
    """Create and remove a temporary file in ``folder``: the only honest test of writability."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".pdgc-probe.", suffix=".tmp")
    except OSError as err:
        raise PermissionError(f"cannot write {option} {str(path)!r}: {err.strerror or err}") from None
    os.close(fd)
    os.unlink(tmp)
