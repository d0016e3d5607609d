"""Outputs are written to a temporary name in the target folder and renamed: no half-written files."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import OutputError


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it vanishes.

    For writers that insist on a file name (ifcopenshell, USD, matplotlib, open3d). ``suffix``
    defaults to the target's own suffix, so that writers choosing a format by extension still do.
    The file gets the usual permissions (0666 less the umask), not mkstemp's private 0600.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{path}: {folder} is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix if suffix is not None else path.suffix, dir=folder)
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_with(path, write) -> Path:
    """Call ``write(binary file object)`` on a temporary file beside ``path``, then rename it over ``path``."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
    return Path(path)


def write_bytes(path, data: bytes) -> Path:
    return write_with(path, lambda fh: fh.write(data))


def write_text(path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


# ---------------------------------------------------------------------------------------------
# Output folders: one complete run or none, one writer at a time


def output_folder(folder) -> Path:
    """The folder a run writes: ``folder``, or where it links to when it is a symbolic link (the run
    replaces the linked folder's set, the link stays; replacing the link by a new folder would leave
    the earlier set, its robot program too, where the link pointed)."""
    folder = Path(folder)
    return Path(os.path.realpath(folder)) if folder.is_symlink() else folder


@contextlib.contextmanager
def folder_lock(folder):
    """Hold an exclusive lock on the output folder ``folder`` (fcntl on ``.NAME.lock`` beside it).

    Raises OutputError at once when another process (or another open in this one) holds it: two runs
    into one folder would mix their files. The lock file is removed on release; a locker that opened
    a file that was removed meanwhile retries on the current one.
    """
    import fcntl

    folder = output_folder(folder)
    parent = folder.parent if str(folder.parent) else Path(".")
    lock = parent / f".{folder.name}.lock"
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot write ({exc.strerror or exc})") from None
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, _umask_mode())
        except OSError as exc:
            raise OutputError(f"{folder}: cannot write ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise OutputError(f"{folder}: another bimadapt run is writing into this folder (lock {lock}); "
                              "wait for it or choose another --out") from None
        try:
            current = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def _link_tree(src: Path, dst: Path) -> None:
    """Hard-link ``src`` (a file or a folder tree) to ``dst``; copy where links fail."""
    import shutil

    def link(a, b):
        try:
            os.link(a, b)
        except OSError:
            shutil.copy2(a, b)

    if src.is_dir() and not src.is_symlink():
        shutil.copytree(src, dst, symlinks=True, copy_function=link)
    elif src.is_symlink():
        os.symlink(os.readlink(src), dst)
    else:
        link(src, dst)


def _recover(folder: Path) -> None:
    """Remove the staging leftovers of an interrupted run; put back a replaced run that was moved aside
    when the new one never arrived."""
    import shutil

    parent = folder.parent if str(folder.parent) else Path(".")
    for p in parent.glob(f".{folder.name}.stage-*"):
        shutil.rmtree(p, ignore_errors=True)
    olds = sorted(parent.glob(f".{folder.name}.old-*"), key=lambda p: p.stat().st_mtime)
    if olds and not folder.exists() and (olds[-1] / "run").is_dir():
        os.rename(olds[-1] / "run", folder)
    for p in olds:
        shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(folder, owned=lambda name: True):
    """Yield an empty staging folder beside ``folder``; on success it replaces ``folder`` as a whole,
    on error (or Ctrl-C) it vanishes and ``folder`` is untouched.

    owned(name) : True for the names of entries that the run owns (its outputs, also those of an
    earlier run); the existing folder's other entries (a user's files, an input kept there) are
    carried over into the new folder unchanged (hard links). The replacement renames the old folder
    aside, renames the new one in and deletes the old one, so that the folder holds one complete run
    (or, if interrupted between the two renames, none; the next run puts the old one back).
    Hold ``folder_lock(folder)`` around it.
    """
    import shutil

    folder = output_folder(folder)
    parent = folder.parent if str(folder.parent) else Path(".")
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: is a file, not a folder")
    try:
        _recover(folder)
        stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.stage-", dir=parent))
        os.chmod(stage, 0o777 & ~_umask_dir())  # mkdtemp's is private 0700
    except OSError as exc:
        raise OutputError(f"{folder}: cannot write ({exc.strerror or exc})") from None
    try:
        yield stage
        old = None
        if folder.exists():
            for entry in folder.iterdir():
                if not owned(entry.name) and not (stage / entry.name).exists():
                    _link_tree(entry, stage / entry.name)
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old-", dir=parent))
            os.rename(folder, old / "run")
        os.rename(stage, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def _umask_dir() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name one file (os.path.samefile if both exist, else resolved paths)."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except OSError:
        return False


def check_output_path(path, inputs=(), suffixes=(), option: str = "output") -> Path:
    """``path`` as a Path; OutputError (naming ``option``) when it lacks one of ``suffixes`` (the
    documented extensions) or is one of ``inputs``: an output never replaces an input."""
    path = Path(path)
    if suffixes and not path.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise OutputError(f"{option} {path}: expected a {' or '.join(suffixes)} file")
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder, not a file")
    for p in inputs:
        if p is not None and same_file(path, p):
            raise OutputError(f"{option} {path}: is an input of this command; it would be overwritten")
    return path
