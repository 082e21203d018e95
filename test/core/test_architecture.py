"""The one-way data flow: the core imports no ROS, plotting or command-line code; the ROS-free packages import
no rclpy; no import cycle between modules; no module over the size limit; registries are filled.

Every module list here comes from walking the package folders, so a new module is covered without editing this file.
"""

import ast
import json
import pathlib
import subprocess
import sys

import mixed_coord
from mixed_coord.core.formations import FORMATIONS
from mixed_coord.core.laws import COUPLINGS
from mixed_coord.core.models import MODELS
from mixed_coord.core.references import PATHS
from mixed_coord.core.topology import TOPOLOGIES

ROOT = pathlib.Path(mixed_coord.__file__).parent
#: packages that must work without ROS 2 installed, and their modules that may import rclpy
ROS_FREE = ("core", "sim", "analysis", "study", "bag")
NEEDS_RCLPY = {"mixed_coord.bag.replay"}
#: what "imports rclpy" means: the ROS 2 client library and the runtime it pulls in
ROS_TOP_LEVEL = ("rclpy", "rosidl_runtime_py", "rcl_interfaces")
#: third-party packages a module may need only optionally (the module is skipped where one is not installed)
OPTIONAL = {"numba"}
MAX_LINES = 620  # "no module over ~600 lines": the formatter writes a long call one argument per line


def module_name(path: pathlib.Path) -> str:
    """``mixed_coord/core/models/base.py`` -> ``mixed_coord.core.models.base``; an ``__init__`` -> its package."""
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_files(package: str = "") -> dict:
    """Module name -> file of every module under ``mixed_coord/<package>`` (recursively, subpackages included)."""
    base = ROOT / package if package else ROOT
    return {module_name(f): f for f in sorted(base.rglob("*.py")) if "__pycache__" not in f.parts}


CORE = sorted(module_files("core"))


def test_core_and_engine_import_no_ros_plotting_or_cli():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in CORE)
        + "import mixed_coord.sim.engine, mixed_coord.sim.result\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'matplotlib', 'rosbags', 'mcap', 'argparse') or m in ('mixed_coord.cli',) "
        "or m.startswith(('mixed_coord.nodes', 'mixed_coord.commands')))\n"
        "print(','.join(bad))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ""


def test_core_modules_are_all_listed():
    """The walk of mixed_coord/core finds every module Python sees there, subpackages (models/ ...) included: every
    folder with Python files is a package (an ``__init__.py``), so no module is left out of the checks here."""
    import pkgutil

    import mixed_coord.core as core

    found = {"mixed_coord.core"} | {m.name for m in pkgutil.walk_packages(core.__path__, "mixed_coord.core.")}
    assert CORE == sorted(found)
    assert {"mixed_coord.core.io", "mixed_coord.core.topics"} <= set(CORE)
    folders = {f.parent for f in module_files("core").values()}
    assert all((d / "__init__.py").exists() for d in folders), sorted(str(d) for d in folders)


def test_ros_free_packages_import_no_rclpy():
    """Every module of core, sim, analysis, study and bag (but bag.replay) imports, in a fresh interpreter, without
    pulling in rclpy; the message names the module that first brought it in."""
    mods = sorted(m for pkg in ROS_FREE for m in module_files(pkg) if m not in NEEDS_RCLPY)
    code = f"""
import importlib, json, sys
ros, failed, skipped = {{}}, {{}}, []
for m in {mods!r}:
    try:
        importlib.import_module(m)
    except ModuleNotFoundError as exc:
        if exc.name in {sorted(OPTIONAL)!r}:
            skipped.append(m)
            continue
        failed[m] = repr(exc)
    except Exception as exc:
        failed[m] = repr(exc)
    for name in sorted(sys.modules):
        if name.split('.')[0] in {ROS_TOP_LEVEL!r} and name not in ros:
            ros[name] = m
print(json.dumps({{"ros": ros, "failed": failed, "skipped": skipped}}))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert not out["failed"], f"modules that do not import: {out['failed']}"
    by_module = {}
    for name, importer in out["ros"].items():
        by_module.setdefault(importer, []).append(name)
    assert not by_module, "ROS-free modules that import rclpy: " + "; ".join(
        f"{m} brings in {', '.join(names[:3])}" for m, names in sorted(by_module.items())
    )
    assert len(mods) > 40 and "mixed_coord.bag.reader" in mods


def _imports(module: str, path: pathlib.Path, modules: set) -> set:
    """The mixed_coord modules ``module`` imports anywhere in its file (top level, functions, classes)."""
    is_package = path.name == "__init__.py"
    out = set()

    def target(name: str) -> None:
        # the longest prefix of a dotted name that is a module of mixed_coord (``a.b.func`` -> ``a.b``)
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name and name != module:
            out.add(name)

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "mixed_coord":
                    target(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                # relative: level 1 is the module's own package (a package's __init__ is its own package)
                pkg = module.split(".") if is_package else module.split(".")[:-1]
                base = ".".join(pkg[: len(pkg) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] != "mixed_coord":
                continue
            for alias in node.names:
                full = f"{base}.{alias.name}"
                target(full if full in modules else base)  # ``from pkg import submodule`` or a name of ``pkg``
    return out


def import_graph() -> dict:
    files = module_files()
    modules = set(files)
    return {m: _imports(m, f, modules) for m, f in files.items()}


def import_cycles(graph: dict) -> list:
    """One cycle ``[a, b, ..., a]`` per strongly connected component of more than one module (Tarjan)."""
    index, low, stack, on_stack, sccs = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                sccs.append(set(scc))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for scc in sccs:
        start = min(scc)
        # breadth-first from start back to start inside the component: a shortest cycle through it
        prev, todo = {start: None}, [start]
        while todo:
            v = todo.pop(0)
            nxt = [w for w in sorted(graph[v]) if w in scc]
            if start in nxt:
                path = [v]
                while prev[path[-1]] is not None:
                    path.append(prev[path[-1]])
                cycles.append([start] + path[::-1][1:] + [start] if len(path) > 1 else [start, v, start])
                break
            for w in nxt:
                if w not in prev:
                    prev[w] = v
                    todo.append(w)
    return sorted(cycles)


def test_import_graph_finds_relative_and_function_level_imports():
    graph = import_graph()
    assert "mixed_coord.core.io" in graph["mixed_coord.commands.run"]  # from ..core.io import ...
    assert "mixed_coord.core.topics" in graph["mixed_coord.bag.convert"]  # from ..core import topics as tp
    assert "mixed_coord.bag.reader" in graph["mixed_coord.commands.bag"]  # inside a function
    assert "mixed_coord.sim.result" in graph["mixed_coord.sim"]  # a package's own relative import
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    cycles = import_cycles(import_graph())
    assert not cycles, "modules that import each other: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_module_over_the_size_limit():
    sizes = {m: len(f.read_text(encoding="utf-8").splitlines()) for m, f in module_files().items()}
    over = sorted((m, n) for m, n in sizes.items() if n > MAX_LINES)
    assert not over, f"modules over {MAX_LINES} lines (split them): " + ", ".join(f"{m} ({n})" for m, n in over)


def test_every_registry_is_filled():
    assert MODELS.names() == ["carlike", "mecanum", "omni3", "unicycle"]
    assert PATHS.names() == ["circle", "figure_eight", "line", "lissajous", "spline"]
    assert "platoon" in FORMATIONS and "triangle" in FORMATIONS
    assert COUPLINGS.names() == ["consensus", "consensus-saturated", "paper"]
    assert TOPOLOGIES.names() == ["complete", "cross-pairs", "none", "pairs", "path", "ring", "star"]


def test_every_module_of_the_package_is_imported_before_any_test():
    """test/conftest.py imports the whole package first: Hypothesis draws some examples from the constants of
    the modules a process has imported, so without it a derandomized test's examples would depend on which
    files an xdist worker ran before it."""
    import pkgutil

    names = {m.name for m in pkgutil.walk_packages(mixed_coord.__path__, "mixed_coord.")}
    assert len(names) > 100 and names <= set(sys.modules), sorted(names - set(sys.modules))
