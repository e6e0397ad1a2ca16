"""The package's layout: no import cycle, STPP without Pyomo (docs/index.md,
"Layout") and the NLP's path without SciPy (docs/performance.md). Imports inside
functions count as well: a late import that closes a cycle is a cycle in the design,
whenever it runs.
"""
import ast
import subprocess
import sys
from pathlib import Path

import auvplan

PACKAGE = Path(auvplan.__file__).parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, name: str) -> set:
    """auvplan modules imported anywhere in the file, inside functions included (``if
    TYPE_CHECKING`` blocks excluded: type hints only).
    """
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.dump(node.test):
            continue
        for sub in ast.walk(node):
            if isinstance(sub, ast.If) and "TYPE_CHECKING" in ast.dump(sub.test):
                continue
            if isinstance(sub, ast.ImportFrom):
                if sub.level:
                    base = package.split(".")
                    base = base[: len(base) - sub.level + 1]
                    mod = ".".join(base + ([sub.module] if sub.module else []))
                else:
                    mod = sub.module or ""
                if mod.startswith("auvplan"):
                    for alias in sub.names:  # "from . import x" imports module x
                        cand = f"{mod}.{alias.name}"
                        if (PACKAGE.parent / (cand.replace(".", "/") + ".py")).exists():
                            out.add(cand)
                        else:  # a name defined in module (or package) mod
                            out.add(mod)
            elif isinstance(sub, ast.Import):
                out.update(a.name for a in sub.names if a.name.startswith("auvplan"))
    return out


def _graph() -> dict:
    graph = {}
    for path in PACKAGE.rglob("*.py"):
        name = _module_name(path)
        graph[name] = {m for m in _imports(path, name) if m != name}
    return graph


def _cycles(graph: dict) -> list:
    """The import cycles of a graph {module: imported modules} (depth-first search)."""
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    # a package imports its own submodules (auvplan.methods.nlp -> auvplan.methods.nlp.method), and
    # they import the package's siblings through it: not a cycle between modules
    return [c for c in cycles if not all(x == c[0] or x.startswith(c[0] + ".") for x in c)]


#: The pipeline's layers, lowest first (docs/index.md, "Layout"): a module may import
#: its own layer and the layers before it, never a later one. ``auvplan`` itself (the
#: version, and the public API imported by name on first use) is below all of them.
LAYERS = ("config", "model", "numerics", "solvers", "methods", "analysis", "outputs",
          "batch", "cli", "__main__")


def _layer(module: str) -> int:
    parts = module.split(".")
    return -1 if len(parts) == 1 else LAYERS.index(parts[1])


def _upward(graph: dict) -> list:
    """The imports of a later layer, as 'importer -> imported'."""
    return sorted(f"{a} -> {b}" for a, imported in graph.items() for b in imported
                  if b in graph and _layer(b) > _layer(a))


def test_every_module_belongs_to_a_layer_and_imports_none_above_it():
    graph = _graph()
    assert {m.split(".")[1] for m in graph if "." in m} == set(LAYERS)
    assert _upward(graph) == []


def test_the_layer_rule_finds_an_upward_import():
    graph = {"auvplan.model.problem": {"auvplan.methods.result"},
             "auvplan.methods.result": {"auvplan.config.loader"},
             "auvplan.config.loader": set()}
    assert _upward(graph) == ["auvplan.model.problem -> auvplan.methods.result"]


def test_no_import_cycle():
    graph = _graph()
    assert "auvplan.solvers.ipopt" in graph and "auvplan.methods.nlp.mapped" in graph
    assert _cycles(graph) == []


def test_the_detector_finds_a_cycle(tmp_path):
    a = tmp_path / "a.py"
    a.write_text("from .b import x\n\ndef f():\n    from .c import y\n")
    assert _imports(a, "auvplan.a") == {"auvplan.b", "auvplan.c"}
    graph = {"auvplan.a": {"auvplan.b"}, "auvplan.b": {"auvplan.c"},
             "auvplan.c": {"auvplan.a"}}
    assert _cycles(graph) == [["auvplan.a", "auvplan.b", "auvplan.c", "auvplan.a"]]


def test_stpp_and_the_solver_layer_do_not_import_pyomo():
    """Neither on import nor where a plan from an NLP file uses the NLP's legs and
    writes its provenance (Pyomo's import is a large part of `auvplan stpp --from`).
    """
    code = ("import sys, types, numpy as np, auvplan.methods.stpp.method as m, "
            "auvplan.solvers.ipopt, "
            "auvplan.analysis.verify, auvplan.outputs.hdf5 as io\n"
            "io.provenance(types.SimpleNamespace(inputs=[]))\n"
            "from auvplan.methods.result import Leg\n"
            "leg = types.SimpleNamespace\n"
            "assert list(m.nlp_leg_ends(leg(control=np.zeros((5, 2)), legs=()))) == [0, 5]\n"
            "ends = m.nlp_leg_ends(leg(control=np.zeros((5, 2)), "
            "legs=[Leg(0.0, 1.0, nodes=2), Leg(1.0, 1.0, nodes=3)]))\n"
            "assert list(ends) == [0, 2, 5], ends\n"
            "print('pyomo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_an_nlp_command_does_not_import_scipy(tmp_path):
    """Pyomo imports SciPy's stats, sparse, spatial and integrate as soon as anything
    imports SciPy (its import hook), a large part of a short `auvplan nlp`
    (docs/performance.md, "The command's own start"): the NLP's path (the checks before
    the solve, the stiffness, the cold starts, the flight check of every level, the
    result file with its provenance) uses numpy alone, the DOP853 tableau a module of
    auvplan's own (auvplan.numerics.dop853_tableau).
    """
    code = ("import sys, pathlib\n"
            "from auvplan.config.loader import load_mission\n"
            "from auvplan.methods.nlp.method import solve_nlp\n"
            "from auvplan.model.problem import Problem\n"
            "from auvplan.model.reach import energy_bound\n"
            "from auvplan.outputs.hdf5 import write_nlp\n"
            f"m = load_mission(pathlib.Path({str(PACKAGE.parent / 'configs')!r}) "
            "/ 'paper_mission.yaml')\n"
            "energy_bound(Problem.from_mission(m))\n"
            "r = solve_nlp(m)\n"
            "assert r.converged and r.levels[-1].flight_error > 0, r.status\n"
            f"write_nlp(pathlib.Path({str(tmp_path / 'nlp.h5')!r}), r)\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] == 'scipy'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_the_public_api_is_reexported_and_imported_on_first_use():
    """``auvplan/__init__.py`` names the public API; ``import auvplan`` imports none of
    its modules (the command line's start), and each name resolves to its module's
    object.
    """
    code = ("import sys, importlib, auvplan\n"
            "assert sorted(k for k in sys.modules if k.startswith('auvplan')) == ['auvplan']\n"
            "for name, module in auvplan._API.items():\n"
            "    assert getattr(auvplan, name) is getattr(importlib.import_module(module), name)\n"
            "assert set(auvplan.__all__) == {'__version__', *auvplan._API}\n"
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr
