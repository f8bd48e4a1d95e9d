"""The dependency arrows point one way: core <- stimuli <- experiments."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
FORBIDDEN = {
    "synergy_core": {"stimuli", "experiments", "analysis", "pyrender", "OpenGL", "psychopy",
                     "trimesh"},
    "stimuli": {"experiments", "psychopy"},
}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_does_not_import_upwards(package):
    offenders = {
        str(p.relative_to(ROOT)): sorted(imported_modules(p) & FORBIDDEN[package])
        for p in (ROOT / package).rglob("*.py")
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_importing_the_core_and_its_cli_loads_nothing_heavy():
    code = (
        "import sys, synergy_core, synergy_core.cli; synergy_core.cli.build_parser(); "
        "heavy = {'pyrender', 'OpenGL', 'psychopy', 'trimesh', 'dask', 'distributed'}; "
        "print(sorted(heavy & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# Inside the core, the stages of the science: a module may import its own stage and earlier
# ones, never a later one (README, Layout). The infrastructure modules import no stage.
CORE = ROOT / "synergy_core"
STAGES = ["errors", "atomic", "config", "body", "io", "demixing", "dynamics", "synthesis",
          "crowd", "cli", "pipeline"]
RANK = {name: max(0, i - 2) for i, name in enumerate(STAGES)}  # errors, atomic, config: 0


def core_module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def core_imports(path: Path) -> set[str]:
    """Fully qualified synergy_core modules a file imports (``from pkg import submodule`` too)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("synergy_core")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if not node.module.startswith("synergy_core"):
                continue
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                is_module = (ROOT / Path(*sub.split("."))).with_suffix(".py").exists() or (
                    ROOT / Path(*sub.split(".")) / "__init__.py"
                ).exists()
                found.add(sub if is_module else node.module)
    return found


def stage_of(module: str) -> str:
    return module.split(".")[1]


def test_core_stages_import_earlier_stages_only():
    wrong = {}
    for path in CORE.rglob("*.py"):
        module = core_module(path)
        if module == "synergy_core":
            continue  # the package's facade re-exports the public names
        for dep in core_imports(path):
            if dep == "synergy_core":
                wrong.setdefault(module, []).append(dep)
            elif RANK[stage_of(dep)] > RANK[stage_of(module)] or (
                RANK[stage_of(module)] == 0 and stage_of(dep) not in ("errors", stage_of(module))
            ):
                wrong.setdefault(module, []).append(dep)
    assert wrong == {}


def test_core_has_no_import_circle():
    graph = {core_module(p): core_imports(p) for p in CORE.rglob("*.py")}
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        if node in path:
            raise AssertionError(" -> ".join(path[path.index(node):] + [node]))
        if node in done or node not in graph:
            return
        for dep in sorted(graph[node]):
            visit(dep, path + [node])
        done.add(node)

    for module in sorted(graph):
        visit(module, [])


def test_every_core_subpackage_says_what_it_holds():
    for init in CORE.glob("*/__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc) > 40, init
