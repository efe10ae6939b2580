"""The import graph of the package keeps the layers of DESIGN §1.

The graph is read from the source with :mod:`ast`, not by importing it: every ``import`` and
``from ... import`` statement counts, at module level or inside a function (a lazy import is a
dependency all the same), including those under ``if TYPE_CHECKING:``. Two rules are checked:
there is no import cycle, and the model and numerics modules import no I/O module of the package
and no I/O library. Every offending edge is reported with its file and line.
"""

import ast
from collections import defaultdict
from pathlib import Path

from conftest import ROOT

PACKAGE = "bluerov_cli"

LAYERS = {
    # DESIGN §1, top to bottom. A module belongs to the layer that lists its first name below
    # the package (``studies.run`` is in ``studies``); ``__init__`` is the package itself.
    "interface": ("cli", "__main__", "console"),
    "studies": ("studies", "report", "sweep"),
    "numerics": ("vehicle", "thrusters", "environment", "pid", "dynamics", "integrate", "design",
                 "simulate", "linearize", "tuning", "metrics", "metric_registry", "analysis",
                 "selection", "statistics", "allocation", "capability",
                 "layout", "engines", "backends", "_kernels", "normals", "_normals_kernels",
                 "__init__"),  # the package's constants (AXES, __version__)
    "edges": ("config", "config_schema", "config_files", "results", "tables", "columns", "plots",
              "drawing", "errors", "shipped", "export", "processes"),
}
"""Which layer each module of the package is in (DESIGN §1)."""

IO_MODULES = LAYERS["interface"] + LAYERS["studies"] + ("config", "config_schema", "config_files",
                                                        "results", "tables", "columns", "plots",
                                                        "drawing")
"""What the numerics may not import from the package: every layer that reads or writes files,
draws figures or talks to the user. ``errors`` (exception types only) is allowed: every layer
raises them."""

IO_LIBRARIES = ("pandas", "matplotlib", "tomllib", "tomli", "tomli_w", "typer", "rich", "jinja2")
"""Libraries of tables, figures, files and terminals that the numerics may not import: they work
on arrays, "never files, pandas or matplotlib" (DESIGN §1)."""

TABLE_NUMERICS = {"analysis": ("pandas",)}
"""The one exception, by design: ``analysis`` fits and tabulates the sensitivity study's grid,
a table of records whose columns are those of ``sensitivity.csv``, and hands tables to the
study; pandas is its data structure there, not I/O (it reads no file and draws nothing)."""


def module_files(package_dir: Path) -> dict[str, Path]:
    """Dotted module name of each ``.py`` file under ``package_dir`` (a package's
    ``__init__.py`` is named by the package)."""
    modules = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(package_dir.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _package_module(name: str, modules) -> str:
    """The module of the package that ``import name`` runs last: ``name`` itself, or the
    longest prefix of it that is a module (``from pkg import CONSTANT`` imports ``pkg``)."""
    while name not in modules:
        name = name.rpartition(".")[0]
    return name


def import_edges(package_dir: Path) -> list[tuple[str, str, str]]:
    """Every import in the package: ``(importer, imported, "file:line")``, each once, sorted.

    ``imported`` is a module of the package, or the top-level name of a library. Relative
    imports are resolved against the importer's package.
    """
    modules = module_files(package_dir)
    root = package_dir.name
    edges = set()
    for importer, path in modules.items():
        is_package = path.name == "__init__.py"
        where = path.relative_to(package_dir.parent)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = importer.split(".")
                    base = base[:len(base) - node.level + (1 if is_package else 0)]
                    base = ".".join(base + ([node.module] if node.module else []))
                else:
                    base = node.module
                # ``from pkg import sub`` imports the module ``pkg.sub`` when there is one
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                           for alias in node.names]
            else:
                continue
            for target in targets:
                if target == root or target.startswith(root + "."):
                    target = _package_module(target, modules)
                else:
                    target = target.split(".")[0]
                if target != importer:
                    edges.add((importer, target, f"{where}:{node.lineno}"))
    return sorted(edges)


def layer_of(module: str) -> str | None:
    """The layer of a module of the package (None if :data:`LAYERS` does not list it)."""
    parts = module.split(".")
    first = parts[1] if len(parts) > 1 else "__init__"
    return next((layer for layer, names in LAYERS.items() if first in names), None)


def cycles(edges) -> list[list[tuple[str, str, str]]]:
    """The import edges inside each set of modules that import one another (the strongly
    connected components with more than one module), one list per set."""
    graph = defaultdict(set)
    for importer, imported, _ in edges:
        graph[importer].add(imported)

    def reachable(start):
        seen, stack = set(), [start]
        while stack:
            for nxt in graph[stack.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append(nxt)
        return seen

    reach = {module: reachable(module) for module in list(graph)}
    components = []
    for module in sorted(reach):
        component = frozenset({module} | {other for other in reach[module]
                                          if module in reach.get(other, ())})
        if len(component) > 1 and component not in components:
            components.append(component)
    return [sorted(e for e in edges if e[0] in component and e[1] in component)
            for component in components]


def io_imports_of_numerics(edges) -> list[tuple[str, str, str]]:
    """The edges by which a numerics module imports an I/O module or library."""
    root = PACKAGE
    offending = []
    for importer, imported, where in edges:
        if layer_of(importer) != "numerics":
            continue
        if imported.startswith(root + "."):
            forbidden = imported.split(".")[1] in IO_MODULES
        else:
            forbidden = imported in IO_LIBRARIES and \
                imported not in TABLE_NUMERICS.get(importer.split(".")[1], ())
        if forbidden:
            offending.append((importer, imported, where))
    return sorted(offending)


def _lines(edges) -> str:
    return "\n".join(f"  {a} -> {b}  ({where})" for a, b, where in edges)


def test_every_module_is_in_a_layer_of_the_design():
    unplaced = [m for m in module_files(ROOT / PACKAGE) if layer_of(m) is None]
    assert not unplaced, ("modules in no layer of DESIGN §1 (add them to LAYERS in "
                          f"tests/test_architecture.py and to the design): {unplaced}")


def test_the_import_graph_has_no_cycle():
    found = cycles(import_edges(ROOT / PACKAGE))
    report = "\n".join(f"cycle {k + 1}:\n{_lines(component)}" for k, component in enumerate(found))
    assert not found, f"{len(found)} import cycle(s), by these imports:\n{report}"


def test_numerics_import_no_io_module_or_library():
    offending = io_imports_of_numerics(import_edges(ROOT / PACKAGE))
    assert not offending, ("numerics modules importing I/O (DESIGN §1: \"never files, pandas or "
                           f"matplotlib\"):\n{_lines(offending)}")


def test_the_checks_find_function_level_relative_and_package_imports(tmp_path):
    """The graph reader on a package made for it: a cycle closed by an import inside a function,
    one by a relative import, a library imported lazily by a numerics module, and imports that
    are allowed."""
    package = tmp_path / PACKAGE
    (package / "studies").mkdir(parents=True)
    files = {
        "__init__.py": "AXES = ()\n",
        "dynamics.py": "from bluerov_cli import AXES\n\ndef engine():\n"
                       "    from bluerov_cli import _kernels\n",
        "_kernels.py": "import numpy\nfrom bluerov_cli import dynamics\n",
        "tuning.py": "from . import errors\n\ndef read():\n    import pandas.io\n"
                     "    from .config import load\n",
        "config.py": "from .tuning import design\n",
        "errors.py": "",
        "studies/__init__.py": "",
        "studies/run.py": "from .. import simulate\nimport pandas\n",
        "simulate.py": "from bluerov_cli.dynamics import engine\n",
    }
    for name, text in files.items():
        (package / name).write_text(text)
    edges = import_edges(package)
    assert {(a, b) for a, b, _ in edges} == {
        ("bluerov_cli.dynamics", "bluerov_cli"), ("bluerov_cli.dynamics", "bluerov_cli._kernels"),
        ("bluerov_cli._kernels", "numpy"), ("bluerov_cli._kernels", "bluerov_cli.dynamics"),
        ("bluerov_cli.tuning", "bluerov_cli.errors"), ("bluerov_cli.tuning", "pandas"),
        ("bluerov_cli.tuning", "bluerov_cli.config"), ("bluerov_cli.config", "bluerov_cli.tuning"),
        ("bluerov_cli.studies.run", "bluerov_cli.simulate"), ("bluerov_cli.studies.run", "pandas"),
        ("bluerov_cli.simulate", "bluerov_cli.dynamics")}
    assert [[(a, b) for a, b, _ in c] for c in cycles(edges)] == [
        [("bluerov_cli._kernels", "bluerov_cli.dynamics"),
         ("bluerov_cli.dynamics", "bluerov_cli._kernels")],
        [("bluerov_cli.config", "bluerov_cli.tuning"),
         ("bluerov_cli.tuning", "bluerov_cli.config")]]
    assert io_imports_of_numerics(edges) == [
        ("bluerov_cli.tuning", "bluerov_cli.config", f"{PACKAGE}/tuning.py:5"),
        ("bluerov_cli.tuning", "pandas", f"{PACKAGE}/tuning.py:4")]
