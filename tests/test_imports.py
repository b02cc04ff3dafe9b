"""The package's import graph: no cycle, and no torch or scikit-learn where none is needed."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pdgc_core"
LAZY_REF = re.compile(r"^(pdgc_core(?:\.\w+)*):\w+$")  # the "module:attr" rows of the tables


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def imports_of(path: Path, modules: set[str], lazy: bool = True) -> set[str]:
    """Modules of the package that ``path`` imports anywhere: at the top, inside functions,
    through ``importlib.import_module("pdgc_core...")`` or a lazy ``"pdgc_core...:attr"``
    reference (``if TYPE_CHECKING:`` blocks never run and are left out; ``lazy=False`` leaves
    out the lazy references too: the rows of a table, resolved on first use)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    skipped = {id(n) for node in ast.walk(tree) if _is_type_checking(node) for n in ast.walk(node)}
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)  # "from . import x", x a module
        elif lazy and isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = LAZY_REF.match(node.value)
            if match:
                found.add(match.group(1))
        elif (
            isinstance(node, ast.Call)
            and ast.unparse(node.func).endswith("import_module")
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            found.add(str(node.args[0].value))
    return {m for m in found if m in modules and m != name}


def import_graph(lazy: bool = True) -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {module_name(p) for p in files}
    return {module_name(p): imports_of(p, modules, lazy) for p in files}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_the_walk_sees_every_kind_of_import(tmp_path):
    graph = import_graph()
    assert "pdgc_core.rl.pretrained" in graph["pdgc_core.strategies.policies"]  # a lazy "module:attr" row
    assert "pdgc_core.rl.train" in graph["pdgc_core.study.agents"]  # a function-local import
    assert "pdgc_core.cli.core" in graph["pdgc_core.cli"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_importing_the_package_loads_no_torch_pandas_or_sklearn():
    proc = _run(
        "import sys, pdgc_core\n"
        "heavy = {'torch', 'sklearn', 'stable_baselines3', 'pandas', 'numba'} & set(sys.modules)\n"
        "assert not heavy, heavy"
    )
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("argv", [["--help"], ["models"], ["train", "--help"], ["reproduce", "--help"]])
def test_the_command_line_loads_torch_only_for_training(argv):
    proc = _run(
        "import sys\n"
        "from pdgc_core.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = {'torch', 'sklearn', 'stable_baselines3'} & set(sys.modules)\n"
        "assert not heavy, heavy"
    )
    assert proc.returncode == 0, proc.stderr


def test_an_rl_policy_without_torch_names_the_extra():
    proc = _run(
        "import sys\n"
        "sys.modules['torch'] = None  # as if torch were not installed\n"
        "from pdgc_core import parse_policy\n"
        "try:\n"
        "    parse_policy('ppo:pretrained', 'model1')\n"
        "except ValueError as err:\n"
        "    print(err)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert "pdgc[rl]" in proc.stdout and "torch" in proc.stdout


def test_a_gp_policy_loads_without_torch():
    proc = _run(
        "import sys\n"
        "import numpy as np\n"
        "from pdgc_core import parse_policy\n"
        "gp = parse_policy('gp:pretrained', 'model1')\n"
        "m = gp(np.array([[0.2], [0.8]]))\n"
        "assert m.shape == (2, 1) and np.all((m >= 0) & (m <= 1)), m\n"
        "heavy = {'torch', 'stable_baselines3'} & set(sys.modules)\n"
        "assert not heavy, heavy"
    )
    assert proc.returncode == 0, proc.stderr


def test_listing_the_models_loads_no_simulator():
    proc = _run(
        "import sys\n"
        "from pdgc_core.cli import main\n"
        "main(['models', '--json'])\n"
        "heavy = {'numba', 'scipy'} & set(sys.modules)\n"
        "assert not heavy, heavy"
    )
    assert proc.returncode == 0, proc.stderr
    assert '"models"' in proc.stdout


def test_training_without_torch_is_one_line_naming_the_extra(tmp_path):
    proc = _run(
        "import sys\n"
        "sys.modules['torch'] = None  # as if torch were not installed\n"
        "from pdgc_core.cli import main\n"
        f"sys.exit(main(['train', 'model1', '--steps', '10', '--out', {str(tmp_path / 'a')!r}]))\n"
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("pdgc: error:") and proc.stderr.count("\n") == 1
    assert "pdgc[rl]" in proc.stderr


# The floors of the house, lowest first: a folder imports only from its own floor and below
# (the rows of a lazy table, e.g. the policy kinds, may name a higher floor: they are resolved
# on first use). ``rl`` and ``optimal`` share a floor and do not import each other.
FLOORS = [{"utils"}, {"core"}, {"strategies"}, {"rl", "optimal"}, {"study"}, {"publish"}, {"cli"}]


def folder_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else None


def floor_of(folder: str) -> int:
    return next(i for i, floor in enumerate(FLOORS) if folder in floor)


def test_every_folder_has_a_floor_and_a_docstring_naming_what_it_may_import():
    folders = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert {f for floor in FLOORS for f in floor} == set(folders)
    for folder in folders:
        doc = ast.get_docstring(ast.parse((PACKAGE / folder / "__init__.py").read_text())) or ""
        assert "import" in doc, f"pdgc_core/{folder}/__init__.py must say what it may import"


def test_no_folder_imports_from_a_higher_floor_or_a_sibling():
    wrong = []
    for module, imported in import_graph(lazy=False).items():
        here = folder_of(module)
        if here is None:
            continue  # the package's own __init__ and __main__ sit above every floor
        for other in imported:
            there = folder_of(other)
            if there is None or there == here:
                continue
            if floor_of(there) >= floor_of(here):
                wrong.append(f"{module} -> {other}")
    assert not wrong, "imports against the floors: " + ", ".join(sorted(wrong))


def test_no_folder_holds_more_than_a_dozen_modules():
    for folder in PACKAGE.rglob("__init__.py"):
        modules = [p for p in folder.parent.glob("*.py") if p.name != "__init__.py"]
        assert len(modules) <= 12, f"{folder.parent.relative_to(PACKAGE.parent)}: {len(modules)} modules"


def test_the_floor_rule_can_fail():
    graph = import_graph(lazy=False)
    assert "pdgc_core.core.models" in graph["pdgc_core.strategies.policies"]
    assert floor_of("core") < floor_of("strategies") < floor_of("rl") == floor_of("optimal")
    assert "pdgc_core.rl.pretrained" not in graph["pdgc_core.strategies.policies"]  # a lazy row only


def test_the_project_folder_is_found_from_any_working_directory(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", "from pdgc_core.utils.paths import repo_root; print(repo_root())"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)},
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(PACKAGE.parent)
