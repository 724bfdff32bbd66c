"""The layout as the architecture: dependencies flow one way (physics at the
bottom, solvers above, orchestration on top), no import cycles, no global
backend choices in library code."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hierarchy", "reduced", "fullfe", "dropswell")
CORE = ("hierarchy", "reduced", "fullfe")
# plotting and file formats belong to the orchestration layer (xarray is an
# in-memory data model: RunResult.to_xarray uses it, files are written above)
NOT_IN_CORE = ("dropswell", "matplotlib", "meshio", "h5py", "netCDF4", "zarr", "skimage", "tqdm", "dask")


def _modules():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            yield name, path


_MODULE_NAMES: set = set()


def _imports(name, path):
    """Every module imported anywhere in the file (function-level imports too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            submodules = {f"{target}.{alias.name}" for alias in node.names}
            # ``from pkg import submodule`` depends on the submodule, not on pkg's __init__
            found.update(submodules)
            if not submodules & _MODULE_NAMES:
                found.add(target)
    return found


MODULES = dict(_modules())
_MODULE_NAMES = set(MODULES)
GRAPH = {}
for _name, _path in MODULES.items():
    GRAPH[_name] = {m for m in _imports(_name, _path) if m in MODULES and m != _name}


def test_the_walk_sees_the_project():
    assert {"hierarchy.constitutive", "reduced.fv2d", "fullfe.solver", "dropswell.cli"} <= set(MODULES)
    assert "hierarchy.constitutive" in GRAPH["reduced.compiled_law"]


def test_no_import_cycles():
    """Tarjan's strongly connected components over the module graph: every
    component must be a single module (a package importing its own submodules
    in ``__init__`` is not a cycle unless a submodule imports the package back)."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("name", [n for n in MODULES if n.split(".")[0] in CORE])
def test_core_does_not_import_orchestration_plotting_or_file_formats(name):
    imported = _imports(name, MODULES[name])
    bad = sorted(m for m in imported if m.split(".")[0] in NOT_IN_CORE)
    assert not bad, f"{name} imports {bad}"


def test_physics_below_solvers():
    """hierarchy (physics, case, level 0) imports neither reduced nor fullfe."""
    for name in MODULES:
        if name.startswith("hierarchy"):
            upward = sorted(m for m in GRAPH[name] if m.split(".")[0] in ("reduced", "fullfe"))
            assert not upward, f"{name} imports {upward}"


# dropswell's folders, bottom to top: a module imports its own part and the
# layers below it, never a layer above nor a sibling part of its own layer
# (the root package holds only __version__ and the lazy public names; plot is
# the public ``ds.plot``; the command line is cli.py with its commands/)
DROPSWELL_LAYERS = (
    {"root": ("dropswell", "dropswell.plot")},
    {"run": ("dropswell.run",)},
    {"sweeps": ("dropswell.sweeps",)},
    {"calibration": ("dropswell.calibration",), "maps": ("dropswell.maps",), "imaging": ("dropswell.imaging",)},
    {"report": ("dropswell.report",)},
    {"command line": ("dropswell.commands", "dropswell.cli", "dropswell.cli_docs", "dropswell.__main__")},
)
_PREFIXES = {prefix: (part, layer) for layer, parts in enumerate(DROPSWELL_LAYERS)
             for part, prefixes in parts.items() for prefix in prefixes}


def _part(name):
    """(part, layer) of a dropswell module (the longest matching prefix), None if it has none."""
    candidates = [p for p in _PREFIXES if name == p or (p != "dropswell" and name.startswith(p + "."))]
    return _PREFIXES[max(candidates, key=len)] if candidates else None


def test_every_dropswell_module_is_in_a_layer_folder():
    """A new flat module has to choose its folder (the layout is the architecture)."""
    homeless = sorted(name for name in MODULES if name.startswith("dropswell") and _part(name) is None)
    assert not homeless, f"not in DROPSWELL_LAYERS: {homeless}"
    assert {"dropswell.run.runner", "dropswell.calibration.engine", "dropswell.maps.regime_map",
            "dropswell.sweeps.store", "dropswell.report.build", "dropswell.imaging.profiles"} <= set(MODULES)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("dropswell")))
def test_dropswell_folders_import_downward(name):
    own, layer = _part(name)
    bad = sorted(target for target in GRAPH[name]
                 if _part(target) is not None and _part(target)[0] != own and _part(target)[1] >= layer)
    assert not bad, f"{name} ({own}, layer {layer}) imports {bad} from its own layer or above"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_global_choices_in_library_code(name):
    text = MODULES[name].read_text(encoding="utf-8")
    assert "matplotlib.use(" not in text
    assert "sys.exit(" not in text or name in ("dropswell.cli", "dropswell.__main__")
    assert "import *" not in text
    assert "DESIGN.md" not in text, "cite docs/ (users do not have DESIGN.md)"


def _private_imports(name, path):
    """``from <project module> import _private`` in the file (dunder names such as __version__ are public)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                target = ".".join(base[: len(base) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] not in PACKAGES:
                continue  # a third-party private name (numba's cache locator) is that library's business
            found += [f"{target}.{a.name}" for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return found


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_imports_another_modules_private_names(name):
    assert not _private_imports(name, MODULES[name])


@pytest.mark.parametrize("path", sorted((ROOT / "tests").glob("*.py")), ids=lambda p: p.name)
def test_tests_use_public_names(path):
    """A test reaches dropswell through its public names, so that a private helper can change freely."""
    assert not [name for name in _private_imports("tests." + path.stem, path) if name.startswith("dropswell")]


def test_one_process_pool_helper():
    """Local worker processes are started in one place (dropswell.run.pools: fork on Linux, the parent watch,
    SIGINT ignored), not once per feature (sweeps, regime maps and calibrations had three copies)."""
    starting = sorted(name for name, path in MODULES.items() if "ProcessPoolExecutor(" in path.read_text(encoding="utf-8"))
    assert starting == ["dropswell.run.pools"]
