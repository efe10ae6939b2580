"""Results folders: atomic CSV writes and ``manifest.toml``.

A run writes into a temporary sibling folder and renames it into place when everything is written,
so a run that fails midway leaves no half-written file under its final name. Single files are
written to a temporary name in the same folder and renamed (``os.replace`` is atomic on POSIX).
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
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import __version__
from bluerov_cli.config import dump_toml
from bluerov_cli.dynamics import thruster_thrusts
from bluerov_cli.engines import ENGINE
from bluerov_cli.environment import STREAM_VERSION
from bluerov_cli.errors import ResultsExistError, raise_if_terminated
from bluerov_cli.layout import (
    CSV_DEGREES,
    STATES,
    THRUST_COLUMNS,
    TIMESERIES_COLUMNS,
    TIMESERIES_UNITS,
)
from bluerov_cli.metric_registry import AXIS_UNITS, METRICS

CSV_FLOAT_FORMAT = "%.10g"
"""Ten significant digits: stable text, far below any physical tolerance."""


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


def csv_text(frame: pd.DataFrame) -> str:
    """A table as CSV text, with a fixed float format so that equal runs give equal bytes."""
    return frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, lineterminator="\n")


def atomic_write_csv(path, frame: pd.DataFrame) -> None:
    """Write a table as CSV atomically (:func:`csv_text`)."""
    atomic_write_text(path, csv_text(frame))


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


def written_files(folder) -> dict[str, str] | None:
    """The files bluerov wrote in ``folder`` by its :data:`MARKER` (None: no readable marker)."""
    try:
        document = tomllib.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
        return {entry["path"]: entry["sha256"] for entry in document["files"]}
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError):
        return None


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
        elif name != MARKER and written.get(name) != _sha256(path):
            foreign.append(name)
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
    foreign = foreign_entries(path, written)
    if written is None:
        raise ResultsExistError(f"{path}: not a bluerov results folder (no {MARKER}); not "
                                f"replacing it; it holds {_listing(foreign)}")
    if foreign:
        raise ResultsExistError(f"{path}: holds files bluerov did not write: "
                                f"{_listing(foreign)}; not replacing it")


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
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
    if path.exists() and not force:
        raise ResultsExistError(f"{path}: results folder exists; use --force to replace it")
    if path.exists() and not path.is_dir():
        raise ResultsExistError(f"{path}: exists and is not a folder")
    if path.exists():
        check_replaceable(path)
    ancestor = _nearest_existing(path.absolute().parent)
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise ResultsExistError(f"{path}: cannot be written ({ancestor} is "
                                f"{'not a folder' if not ancestor.is_dir() else 'read-only'})")
    return path


def remove_written(folder) -> bool:
    """Delete the files bluerov wrote in ``folder`` (its :data:`MARKER`), then the folders
    they leave empty; anything else stays. Returns whether ``folder`` is gone."""
    folder = Path(folder)
    for name in written_files(folder) or {}:
        if (folder / name).is_file() and not (folder / name).is_symlink():
            (folder / name).unlink()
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


def metrics_frame(result, *, labels=None, axis_labels=None) -> pd.DataFrame:
    """Time-domain metrics of a :class:`~bluerov_cli.simulate.SimulationResult`.

    One row per scenario and axis: identifiers, the axis's ``unit``, one column per entry of
    :data:`bluerov_cli.metric_registry.METRICS` in its unit on the axis (heading errors in
    degrees), status and divergence time [s].

    Parameters
    ----------
    result : SimulationResult
    labels : sequence of dict, optional
        Extra identifying columns per scenario (e.g. objective, sweep parameters), put first.
    axis_labels : sequence of dict, optional
        Extra columns per scenario and axis, ``{axis: {column: value}}``, put last (e.g. the
        linear metrics of the scenario's gains).
    """
    per_axis = result.axis_metrics()
    status = result.status
    rows = []
    for c, sc in enumerate(result.scenarios):
        for axis in per_axis:
            row = dict(labels[c]) if labels is not None else {}
            row.update({"case": sc.name, "scenario": sc.index, "sample": sc.sample,
                        "seed": sc.seed, "axis": axis, "unit": AXIS_UNITS[axis]})
            row.update({m.column: m.to_csv(axis, float(per_axis[axis][m.key][c]))
                        for m in METRICS})
            row.update({"status": status[c], "diverged_at_s": float(result.diverged_at_s[c])})
            if axis_labels is not None:
                row.update(axis_labels[c].get(axis, {}))
            rows.append(row)
    return pd.DataFrame(rows)


def gains_frame(gain_sets: dict) -> pd.DataFrame:
    """Every gain set used: one row per set and axis (kp, ki, kd, n and provenance)."""
    rows = []
    for label, gains in gain_sets.items():
        for axis in ("surge", "sway", "yaw"):
            g = gains[axis]
            rows.append({"gains": label, "axis": axis, "kp": g.kp, "ki": g.ki, "kd": g.kd,
                         "n": g.n, "source": str(gains.provenance.get("source", ""))})
    return pd.DataFrame(rows)


TAU_F_SIGNALS = STATES.names[STATES["tau_f"]]
"""The recorded low-passed thrust from which the thrusters' thrusts follow."""


def timeseries_frame(result, columns=None) -> pd.DataFrame:
    """Trajectories in long format (one row per scenario and record time), angles in degrees:
    the columns and units of :data:`bluerov_cli.layout.TIMESERIES_COLUMNS`, and for a vehicle
    with thrusters each thruster's thrust [N] (:data:`bluerov_cli.layout.THRUST_COLUMNS`).

    Parameters
    ----------
    result : bluerov_cli.simulate.SimulationResult
    columns : sequence of int, optional
        Scenarios to include (all by default).
    """
    columns = range(len(result.scenarios)) if columns is None else list(columns)
    blocks = []
    for c in columns:
        scenario = result.scenarios[c]
        block = {"case": scenario.name, "sample": scenario.sample, "scenario": scenario.index,
                 "time_s": result.time_s}
        for name in result.signals:
            block[name] = result.signal(name)[:, c]
        if scenario.vehicle.thrusters is not None and set(TAU_F_SIGNALS) <= set(result.signals):
            # Each thruster's thrust, a function of the recorded tau_f (no state of its own).
            thrusts = thruster_thrusts(scenario.vehicle, [block[name] for name in TAU_F_SIGNALS])
            block.update(zip(THRUST_COLUMNS, thrusts))
        blocks.append(pd.DataFrame(block))
    frame = pd.concat(blocks, ignore_index=True)
    for name in result.signals:
        if STATES.rows[STATES.index(name)].unit in CSV_DEGREES:
            frame[name] = np.degrees(frame[name])
    return frame.rename(columns=TIMESERIES_COLUMNS)


TABLE_FORMATS = ("csv", "parquet")
"""The formats of ``metrics`` and ``timeseries`` tables (``--format``)."""

PARQUET_ROWS = 1_000_000
"""Time series of more rows than this are written as Parquet when no format is chosen (a CSV of
that size is some 110 MB); metrics, gains and summaries stay CSV unless Parquet is chosen."""


def timeseries_format(rows: int, chosen: str | None = None) -> str:
    """The format of a time series of ``rows`` rows: ``chosen``, else CSV up to
    :data:`PARQUET_ROWS` rows and Parquet beyond."""
    return chosen or ("parquet" if rows > PARQUET_ROWS else "csv")


def atomic_write_parquet(path, frame: pd.DataFrame) -> None:
    """Write a table as Parquet (pyarrow) through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        frame.to_parquet(tmp, engine="pyarrow", index=False)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table(folder, name: str, frame: pd.DataFrame, table_format: str = "csv") -> Path:
    """Write ``frame`` as ``folder/NAME.csv`` or ``folder/NAME.parquet``; returns the path."""
    if table_format not in TABLE_FORMATS:
        raise ValueError(f"unknown table format {table_format!r}; expected csv or parquet")
    path = Path(folder) / f"{name}.{table_format}"
    (atomic_write_csv if table_format == "csv" else atomic_write_parquet)(path, frame)
    return path


def table_path(folder, name: str) -> Path | None:
    """``folder/NAME.parquet`` or ``folder/NAME.csv``, whichever a result wrote (None: neither)."""
    for table_format in TABLE_FORMATS:
        path = Path(folder) / f"{name}.{table_format}"
        if path.is_file():
            return path
    return None


def read_table(path) -> pd.DataFrame:
    """A table a result wrote, CSV or Parquet by its suffix (CSV as :func:`read_table_text`)."""
    path = Path(path)
    if path.suffix == ".parquet":
        return pd.read_parquet(path, engine="pyarrow")
    return read_table_text(path.read_text(encoding="utf-8"))


def read_table_text(text: str) -> pd.DataFrame:
    """A CSV table's text as a frame: empty fields stay empty strings in text columns and NaN in
    number columns, as written."""
    return pd.read_csv(StringIO(text), keep_default_na=False, na_values=[""])


def timeseries_dataset(frame: pd.DataFrame):
    """A time-series table as an ``xarray.Dataset`` on dimensions ``(scenario, time_s)``.

    The data variables are the signal columns of :data:`bluerov_cli.layout.TIMESERIES_UNITS`
    (same names, same units: angles in degrees) and the thrusters' columns
    (:data:`bluerov_cli.layout.THRUST_COLUMNS`, N), each with its ``units`` attribute; every
    other column (case, sample, objective, ...) is a coordinate along ``scenario``.
    """
    import xarray  # lazy: an optional dependency (the ``xarray`` extra)

    units = {**TIMESERIES_UNITS, **dict.fromkeys(THRUST_COLUMNS, "N")}
    signals = [column for column in frame.columns if column in units]
    labels = [column for column in frame.columns
              if column not in signals and column not in ("scenario", "time_s")]
    dataset = xarray.Dataset.from_dataframe(frame.set_index(["scenario", "time_s"])[signals])
    per_scenario = frame.drop_duplicates("scenario").set_index("scenario")
    dataset = dataset.assign_coords({label: ("scenario", per_scenario.loc[
        dataset["scenario"].to_numpy(), label].to_numpy()) for label in labels})
    for signal in signals:
        dataset[signal].attrs["units"] = units[signal]
    dataset["time_s"].attrs["units"] = "s"
    return dataset


METRIC_UNITS = {"rise_time_s": "s", "settling_time_s": "s", "overshoot_pct": "%",
                "saturation_time_s": "s", "diverged_at_s": "s"}
"""Units of the metrics columns that have one unit on every axis (the error metrics are in
the ``unit`` of their row, :data:`AXIS_UNITS`)."""


def metrics_dataset(frame: pd.DataFrame):
    """A metrics table as an ``xarray.Dataset`` on dimensions ``(scenario, axis)``, with the
    columns' names and units (``units`` attributes; ``unit`` is a coordinate along ``axis``)."""
    import xarray  # lazy: an optional dependency (the ``xarray`` extra)

    table = frame.drop(columns="unit").set_index(["scenario", "axis"])
    dataset = xarray.Dataset.from_dataframe(table)
    dataset = dataset.assign_coords(unit=("axis", [AXIS_UNITS[a] for a in
                                                   dataset["axis"].to_numpy()]))
    for column, unit in METRIC_UNITS.items():
        if column in dataset:
            dataset[column].attrs["units"] = unit
    return dataset


def dataset(frame: pd.DataFrame, table: str):
    """A ``timeseries`` or ``metrics`` table as an ``xarray.Dataset``
    (:func:`timeseries_dataset`, :func:`metrics_dataset`)."""
    return {"timeseries": timeseries_dataset, "metrics": metrics_dataset}[table](frame)
