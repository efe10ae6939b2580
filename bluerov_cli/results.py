"""Results folders: atomic writes, the folder's replacement, and ``manifest.toml``.

A run writes into a temporary sibling folder and renames it into place when everything is written,
so a run that fails midway leaves no half-written file under its final name. Single files are
written to a temporary name in the same folder and renamed (``os.replace`` is atomic on POSIX).
Free of pandas (the tables are :mod:`bluerov_cli.tables`), so that a command can prepare its
folder and manifest before it loads it.
"""

from __future__ import annotations

import ctypes
import errno as os_errno
import fcntl
import glob
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import tomllib
from contextlib import contextmanager, suppress
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path, PurePosixPath

from bluerov_cli import __version__
from bluerov_cli.config import dump_toml
from bluerov_cli.engines import ENGINE
from bluerov_cli.environment import STREAM_VERSION
from bluerov_cli.errors import ResultsExistError, raise_if_terminated


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


FILE_MODE = 0o666 & ~_umask()
"""Mode of written files: what ``open`` would give (temporary files start private)."""
DIR_MODE = 0o777 & ~_umask()


MARKER = ".bluerov-results"
"""The file every results folder bluerov makes holds: each file it wrote there and its
SHA-256, so that ``--force`` can tell its own files from a user's and remove only its own."""
STAGING_MARK = ".bluerov-staging"
"""Marks a staging folder as bluerov's while it is being written (removed before it is
renamed into place)."""
FAULT_ENV = "BLUEROV_FAULT_AFTER_FILE_OPS"
"""Test hook (in the spirit of SQLite's fault injection): with ``k`` here, the process ends at
once (``os._exit``, like a kill -9) after the k-th file operation of writing and replacing a
results folder, so that a test can stop it at every point of the replacement."""
FAULT_EXIT_CODE = 87
_file_ops = 0


def file_operation() -> None:
    """Count one file operation; end the process here if :data:`FAULT_ENV` says so."""
    global _file_ops
    _file_ops += 1
    limit = os.environ.get(FAULT_ENV)
    if limit is not None and _file_ops >= int(limit):
        os._exit(FAULT_EXIT_CODE)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except OSError as exc:  # disk full, file too large, ...: say which file
        Path(tmp).unlink(missing_ok=True)
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    file_operation()


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def folder_checksums(folder) -> dict[str, str]:
    """``{relative path: SHA-256}`` of every regular file under ``folder`` but the marks."""
    folder = Path(folder)
    return {path.relative_to(folder).as_posix(): _sha256(path)
            for path in sorted(folder.rglob("*"))
            if path.is_file() and not path.is_symlink()
            and path.relative_to(folder).as_posix() not in (MARKER, STAGING_MARK)}


def _inside(name) -> bool:
    """Whether the marker's entry ``name`` is a path inside the folder: relative, in POSIX form,
    without ``..`` or ``.`` (what :func:`staged_folder` writes)."""
    if not isinstance(name, str) or not name or "\\" in name or "\0" in name:
        return False
    path = PurePosixPath(name)
    return not path.is_absolute() and path.as_posix() == name and not any(
        part in ("..", ".") for part in path.parts)


def written_files(folder) -> dict[str, str] | None:
    """The files bluerov wrote in ``folder`` by its :data:`MARKER` (None: no readable marker,
    or one that names a path outside the folder, which bluerov never writes: such a marker is
    not trusted with anything, so that no marker copied or edited can have a file elsewhere
    deleted)."""
    try:
        document = tomllib.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
        written = {entry["path"]: entry["sha256"] for entry in document["files"]}
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError):
        return None
    return written if all(_inside(name) for name in written) else None


def foreign_entries(folder, written: dict[str, str] | None) -> list[str]:
    """What in ``folder`` bluerov did not write: files not in ``written`` or changed since
    (checksum), symbolic links, folders holding none of its files (relative paths)."""
    folder = Path(folder)
    written = written or {}
    own_dirs = {parent.as_posix() for name in written for parent in Path(name).parents}
    foreign = []
    for path in sorted(folder.rglob("*")):
        name = path.relative_to(folder).as_posix()
        if path.is_symlink() or not (path.is_file() or path.is_dir()):
            foreign.append(name)
        elif path.is_dir():
            if name not in own_dirs:
                foreign.append(name + "/")
        elif name != MARKER and (name not in written or written[name] != _sha256(path)):
            foreign.append(name)  # a file not listed is foreign unread
    # a folder listed as foreign stands for what it holds
    return [n for n in foreign if not any(n.startswith(d) and n != d for d in foreign
                                          if d.endswith("/"))]


def _listing(names: list[str], most: int = 5) -> str:
    shown = ", ".join(names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


def check_replaceable(path) -> None:
    """Refuse to replace ``path`` unless bluerov made it and every file in it is one bluerov
    wrote, unchanged (an empty folder is replaceable)."""
    path = Path(path)
    if not path.is_dir() or not any(path.iterdir()):
        return
    written = written_files(path)
    if written is None:  # refused at once: nothing under it is read (it may be anything, /)
        held = sorted(entry.name + ("/" if entry.is_dir() and not entry.is_symlink() else "")
                      for entry in path.iterdir())
        why = (f"its {MARKER} is not one bluerov wrote" if os.path.lexists(path / MARKER)
               else f"no {MARKER}")
        raise ResultsExistError(f"{path}: not a bluerov results folder ({why}); not "
                                f"replacing it; it holds {_listing(held)}")
    foreign = foreign_entries(path, written)
    if foreign:
        raise ResultsExistError(f"{path}: holds files bluerov did not write: "
                                f"{_listing(foreign)}; not replacing it")


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists, a link to nowhere included (which is then
    no folder to write in)."""
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def check_destination(path, *, force: bool) -> Path:
    """Refuse an existing results folder unless ``force`` and bluerov made it
    (:func:`check_replaceable`), a symbolic link, or a place that cannot be written; before
    any work. Returns the folder as a Path."""
    path = Path(path)
    if path.is_symlink():
        raise ResultsExistError(f"{path}: is a symbolic link; give the folder itself "
                                f"({os.path.realpath(path)})")
    if path.exists() and not path.is_dir():
        raise ResultsExistError(f"{path}: exists and is not a folder")
    if path.exists() and not force:
        raise ResultsExistError(f"{path}: results folder exists; use --force to replace it")
    if path.exists():
        check_replaceable(path)
    _check_writable(path)
    return path


def check_file_destination(path, *, force: bool) -> Path:
    """Refuse to write the file ``path`` where it is a folder, where it exists unless
    ``force``, or where it cannot be written (its folder read-only, or a file); before any
    work. Returns it as a Path."""
    path = Path(path)
    if path.is_dir():
        raise ResultsExistError(f"{path}: is a folder")
    if os.path.lexists(path) and not force:
        raise ResultsExistError(f"{path}: exists; use --force to replace it")
    _check_writable(path)
    return path


def _check_writable(path: Path) -> None:
    """Refuse ``path`` if the nearest of its folders that exists is no folder or read-only."""
    ancestor = _nearest_existing(path.absolute().parent)
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise ResultsExistError(f"{path}: cannot be written ({ancestor} is "
                                f"{'not a folder' if not ancestor.is_dir() else 'read-only'})")


def remove_written(folder) -> bool:
    """Delete the files bluerov wrote in ``folder`` (its :data:`MARKER`), then the folders
    they leave empty; anything else stays. Returns whether ``folder`` is gone."""
    folder = Path(folder)
    inside = folder.resolve()
    for name in written_files(folder) or {}:
        path = folder / name
        # only a regular file that is where the marker says, under no link to elsewhere
        if path.is_file() and not path.is_symlink() and path.resolve().parent.is_relative_to(
                inside):
            path.unlink()
            file_operation()
    (folder / MARKER).unlink(missing_ok=True)
    file_operation()
    return remove_empty_folders(folder)


def remove_empty_folders(folder: Path) -> bool:
    """rmdir ``folder`` and the folders under it that are empty, deepest first."""
    for sub in sorted((p for p in folder.rglob("*") if p.is_dir() and not p.is_symlink()),
                      key=lambda p: len(p.parts), reverse=True):
        with suppress(OSError):
            sub.rmdir()
            file_operation()
    try:
        folder.rmdir()
    except OSError:
        return False
    file_operation()
    return True


def lock_folder(folder: Path, *, wait: bool = True) -> int | None:
    """An exclusive ``flock`` on the folder itself (its descriptor), or None if another process
    holds it and ``wait`` is False. The lock goes with the folder through renames and ends with
    the process however it ends, so a folder no process locks was left by a dead one."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def clean_stale(final) -> None:
    """Remove the staging and set-aside folders of ``final`` (``.NAME.*.partial``,
    ``.NAME.*.old``) that runs killed midway left: only bluerov's (marked), only those no live
    process locks. A set-aside folder of a run killed between its two renames (``final``
    missing) is put back first."""
    final = Path(final)
    if not final.parent.is_dir():
        return
    for suffix in (".old", ".partial"):
        for path in sorted(final.parent.glob(f".{glob.escape(final.name)}.*{suffix}")):
            if path.is_symlink() or not path.is_dir():
                continue
            fd = lock_folder(path, wait=False)
            if fd is None:
                continue  # a live run's
            try:
                if (path / STAGING_MARK).is_file():
                    shutil.rmtree(path)
                elif not any(p.is_file() or p.is_symlink() for p in path.rglob("*")):
                    remove_empty_folders(path)  # reserved and never filled, or emptied
                elif written_files(path) is not None and not foreign_entries(
                        path, written_files(path)):
                    if suffix == ".old" and not final.exists():
                        os.rename(path, final)
                    else:
                        remove_written(path)
            finally:
                os.close(fd)


RENAME_EXCHANGE = 2
"""``renameat2`` flag: swap two paths in one atomic step (Linux 3.15+)."""
_libc = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def _exchange(a: Path, b: Path) -> bool:
    """Swap folders ``a`` and ``b`` atomically; False where the system cannot."""
    renameat2 = getattr(_libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    errno = ctypes.get_errno()
    if errno in (os_errno.EINVAL, os_errno.ENOSYS, os_errno.ENOTSUP):
        return False
    raise OSError(errno, os.strerror(errno), str(a), None, str(b))


@contextmanager
def staged_folder(final, *, exchange: bool = True):
    """Yield a temporary folder beside ``final``; on success it replaces ``final`` whole.

    ``final`` under its name always holds the old results or the new ones, whole: where the
    system can, the two folders are swapped in one atomic step (``renameat2`` with
    ``RENAME_EXCHANGE``; ``exchange=False`` forbids it, for tests); elsewhere the old folder is
    renamed aside, the new one in, and a kill between the two is undone by the next run
    (:func:`clean_stale`). Then only the files bluerov wrote in the old folder are deleted.
    A :data:`MARKER` in the new folder lists its files with their checksums.

    On failure (or SIGTERM, turned into an exception by the command line) the temporary folder
    is removed and ``final`` is left as it was; one left by a kill is removed by the next run.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(final)
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".partial", dir=final.parent))
    locks = [lock_folder(staging)]
    try:
        (staging / STAGING_MARK).touch()
        os.chmod(staging, DIR_MODE)
        yield staging
        entries = [{"path": name, "sha256": digest}
                   for name, digest in folder_checksums(staging).items()]
        atomic_write_text(staging / MARKER, dump_toml({"files": entries}))
        if final.exists():
            check_replaceable(final)  # again: a user may have added a file meanwhile
            locks.append(lock_folder(final))
        raise_if_terminated()  # a SIGTERM whose exception was swallowed on the way: no commit
        (staging / STAGING_MARK).unlink()
        file_operation()
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for fd in locks:
            os.close(fd)
        raise
    try:
        if len(locks) == 1:
            os.rename(staging, final)
            file_operation()
        elif exchange and _exchange(staging, final):
            file_operation()
            remove_written(staging)  # the old results, now under the staging name
        else:
            aside = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old",
                                          dir=final.parent))
            os.rename(final, aside)
            file_operation()
            os.rename(staging, final)
            file_operation()
            remove_written(aside)
    finally:
        for fd in locks:
            os.close(fd)


def git_revision() -> str:
    """The checkout's git revision, ``+dirty`` with local changes; ``unknown`` outside a checkout.

    An installed wheel is no checkout, even inside some other repository's working tree.
    """
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():  # a folder in a clone, a file in a git worktree
        return "unknown"
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                "bluerov_cli", "configs"], capture_output=True, text=True,
                               timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


def package_versions() -> dict:
    """Versions of the packages that shape the numbers (read from metadata, not imported)."""
    out = {"bluerov-cli": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "control", "pandas", "matplotlib", "numba"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    out["engine"] = ENGINE
    return out


def case_files(case) -> list[tuple[str, Path | None]]:
    """``(role, path)`` of the files a :class:`~bluerov_cli.config.Case` was read from: the case,
    its vehicle and gains, and the base case (None unless ``tuned``)."""
    return [("case", case.path), ("vehicle", case.vehicle_path), ("gains", case.gains_path),
            ("base_case", case.base_case_path)]


def sweep_files(sweep) -> list[tuple[str, Path | None]]:
    """``(role, path)`` of the files a :class:`~bluerov_cli.config.Sweep` was read from: the
    sweep, each case's files, the base case, the objectives' gains and objective files, and the
    gains files of a ``gains`` grid."""
    files = [("sweep", sweep.path)]
    for case in sweep.cases:
        files.extend(case_files(case))
    if sweep.base_case is not None:
        files.extend(case_files(sweep.base_case))
    for objective in sweep.objectives:
        files += [("gains", objective.gains_path), ("objective", objective.objective_path)]
    files.extend(("gains", path) for path in sweep.grid.get("gains", ()))
    return files


def display_path(path) -> str:
    """``path`` relative to the working directory when it lies inside it, else absolute."""
    path = Path(path).resolve()
    try:
        return path.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return str(path)


def input_entries(files) -> list[dict]:
    """The ``[[inputs]]`` of a manifest: each input file once, with every role it played, its
    path, its SHA-256 and its contents as tables (so the manifest alone says what ran).

    Parameters
    ----------
    files : iterable of (str, path or None)
        ``(role, path)`` pairs, e.g. from :func:`case_files`; a file given twice is listed once,
        a None path (an input not given) not at all.
    """
    entries = {}
    for role, path in files:
        if path is None:
            continue
        absolute = Path(path).resolve()
        if absolute in entries:
            if role not in entries[absolute]["roles"]:
                entries[absolute]["roles"].append(role)
            continue
        data = absolute.read_bytes()  # the bytes hashed are the bytes embedded
        entries[absolute] = {"roles": [role], "path": display_path(absolute),
                             "absolute": str(absolute),
                             "sha256": hashlib.sha256(data).hexdigest(),
                             "contents": tomllib.loads(data.decode("utf-8"))}
    return list(entries.values())


def manifest(*, command: str, config: dict, seed: int | None, wall_time_s: float,
             extra: dict | None = None, inputs=()) -> dict:
    """The ``manifest.toml`` document of a run.

    ``created`` and ``wall_time_s`` describe the run; every other entry is a pure function of the
    inputs, and the CSV files never contain either.

    Parameters
    ----------
    command : str
    config : dict
        The resolved configuration (every default filled in).
    seed : int or None
    wall_time_s : float
        [s].
    extra : dict, optional
        Further top-level entries.
    inputs : iterable of (str, path), optional
        ``(role, path)`` of the files read (:func:`case_files`, :func:`sweep_files`), embedded
        as ``[[inputs]]`` (:func:`input_entries`); their relative paths are relative to
        ``working_directory``.
    """
    doc = {
        "command": command,
        "argv": sys.argv[1:],
        "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "wall_time_s": round(wall_time_s, 3),
        "seed": seed,
        "streams": STREAM_VERSION,  # the random streams' generator (environment.py)
        "git_revision": git_revision(),
        "versions": package_versions(),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpus": os.cpu_count()},
        "working_directory": str(Path.cwd()),
        "config": config,
    }
    if extra:
        doc.update(extra)
    entries = input_entries(inputs)
    if entries:
        doc["inputs"] = entries
    return doc


def write_manifest(folder, document: dict) -> None:
    atomic_write_text(Path(folder) / "manifest.toml", dump_toml(document))
