"""The configuration files shipped with the package, and copying them for editing.

The repository's top-level ``configs/`` folder is the package ``bluerov_cli.configs``
(``pyproject.toml`` maps one onto the other), so a checkout, an editable install and an installed
wheel all find the same files here, whatever the working directory.
"""

from __future__ import annotations

import os
import shutil
from contextlib import suppress
from importlib.resources import files
from pathlib import Path

from bluerov_cli.errors import BluerovError

CONFIGS = Path(files("bluerov_cli.configs"))
"""The shipped configuration folder: ``cases/``, ``gains/``, ``objectives/``, ``reference/``,
``sweeps/``, ``vehicles/`` (pip unpacks wheels, so this is a real folder)."""

DEFAULT_CASE = CONFIGS / "cases" / "1-30-0.1-fx-lv1.toml"
"""The paper's base case (1 m/s at 30°, cv 0.1, fixed gains, noise level 1)."""

OBJECTIVES = CONFIGS / "objectives"
"""Where objective names (``balanced``, ``rapid``) are looked up."""

REFERENCE = CONFIGS / "reference"
"""The paper's values, transcribed (``paper_values.toml``, Figure 13 as CSV)."""


class DestinationExistsError(BluerovError):
    """Copying the shipped configs would replace a file that is already there (bad input)."""


def shipped_files() -> list[Path]:
    """Every shipped configuration file, relative to :data:`CONFIGS`, sorted.

    The package's own Python files (``__init__.py`` and its byte code) are not configuration.
    """
    return sorted(path.relative_to(CONFIGS) for path in CONFIGS.rglob("*")
                  if path.is_file() and "__pycache__" not in path.parts
                  and path.name != "__init__.py")


def copy_configs(destination) -> list[Path]:
    """Copy the shipped configuration files into ``destination``, for editing.

    The folder layout is kept, so the relative paths inside the files (a case's
    ``vehicle = "../vehicles/..."``) name the copies. Nothing is replaced: when any of the files
    is already there, nothing is written.

    Parameters
    ----------
    destination : str or os.PathLike
        Folder to copy into (created when missing; it may hold other files).

    Returns
    -------
    list of Path
        The files written, in ``destination``.

    Raises
    ------
    DestinationExistsError
        Some of the files exist in ``destination`` already (a link counts, even one to
        nowhere), or ``destination`` or a folder of the files is not a folder.
    """
    destination = Path(destination)
    names = shipped_files()
    in_the_way = _in_the_way(destination, names)
    if in_the_way:
        raise DestinationExistsError(f"{in_the_way[0]}; nothing copied")
    written, made = [], []
    try:
        for name in names:
            target = destination / name
            for folder in reversed([target.parent, *target.parent.parents]):
                if not folder.is_dir():
                    folder.mkdir()
                    made.append(folder)
            # "x": a file that appeared since the check above is not replaced either.
            with (CONFIGS / name).open("rb") as source, target.open("xb") as copy:
                written.append(target)
                shutil.copyfileobj(source, copy)
    except BaseException:  # a copy stopped midway (a full disk, Ctrl-C) takes back its own
        for path in written:
            path.unlink(missing_ok=True)
        for folder in reversed(made):
            with suppress(OSError):
                folder.rmdir()
        raise
    return written


def _in_the_way(destination: Path, names: list[Path]) -> list[str]:
    """What keeps the shipped files ``names`` from being copied into ``destination``, as
    messages: a file (or a link, even to nowhere) where one of them goes, or anything but a
    folder where a folder of them goes; empty when nothing does."""
    ancestor = destination
    while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return [f"{ancestor}: exists and is not a folder"]
    folders = sorted({folder for name in names for folder in (destination / name).parents
                      if destination in (folder, *folder.parents)})
    blocked = [f"{folder}: exists and is not a folder" for folder in folders
               if os.path.lexists(folder) and not folder.is_dir()]
    present = [destination / name for name in names if os.path.lexists(destination / name)]
    if present:
        blocked.append(f"{present[0]}: exists ({len(present)} of the {len(names)} shipped "
                       f"files {'is' if len(present) == 1 else 'are'} there already)")
    return blocked
