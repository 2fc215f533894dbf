"""Import rules of the source tree, checked statically (ast) so the check is fast.

* ``track_builder`` imports nothing of ``skeleton_exudyn``;
* inside ``skeleton_exudyn`` each layer imports only itself and the layers below it
  (core < model < solvers < control < run < studies < analysis < ui < envs < cli), so
  ``model`` and ``solvers`` import nothing of ``run``, ``analysis``, ``ui`` or ``cli``;
  ``studies`` (what runs many simulations: the line optimizer) sits on ``run`` (the sweep
  runner and the run loop) and below ``analysis`` (which reads run logs only); ``envs`` (the
  Gymnasium environment) sits above ``ui`` because its ``rgb_array`` frames are the play
  renderer's (``ui.offscreen``), and below ``cli``;
* only ``ui`` imports pygame;
* no import cycles between modules (imports inside functions included: a cycle broken only
  by importing late is still a cycle in the design).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("track_builder", "skeleton_exudyn")
LAYERS = (
    "core",
    "model",
    "solvers",
    "control",
    "run",
    "studies",
    "analysis",
    "ui",
    "envs",
    "cli",
)


def module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted module name of a source file under root (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    """``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``): imports for annotations only."""
    name = test.attr if isinstance(test, ast.Attribute) else getattr(test, "id", None)
    return name == "TYPE_CHECKING"


def imports_of(path: Path, *, typing: bool = False, root: Path = ROOT) -> set[str]:
    """Every module a source file imports (absolute names; relative imports resolved);
    imports under ``if TYPE_CHECKING:`` only with ``typing``."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    tree = ast.parse(path.read_text(), str(path))
    typing_only = (
        set()
        if typing
        else {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and _is_type_checking(block.test)
            for stmt in block.body
            for n in ast.walk(stmt)
        }
    )
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            # ``from pkg import module`` imports a module too
            found.update(f"{mod}.{alias.name}" for alias in node.names)
    return found


def source_modules() -> dict[str, set[str]]:
    """Module name -> the names it imports, for every source file of both packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[module_name(path)] = imports_of(path)
    return out


MODULES = source_modules()


def internal(imported: set[str]) -> set[str]:
    """The imported names that are modules of this source tree."""
    return {m for m in imported if m in MODULES}


def layer(module: str) -> int | None:
    """Index of a skeleton_exudyn module's layer in LAYERS (None: the package root)."""
    parts = module.split(".")
    if parts[0] != "skeleton_exudyn" or len(parts) < 2:
        return None
    return LAYERS.index(parts[1])


def test_the_tree_is_found_and_every_module_of_skeleton_exudyn_is_in_a_layer() -> None:
    assert len(MODULES) > 50
    for m in MODULES:
        if m.startswith("skeleton_exudyn."):
            assert m.split(".")[1] in LAYERS, f"{m}: not in a layer package {LAYERS}"


def test_track_builder_imports_nothing_of_the_simulator() -> None:
    bad = {
        m: sorted(i for i in imp if i.split(".")[0] == "skeleton_exudyn")
        for m, imp in MODULES.items()
        if m.split(".")[0] == "track_builder"
    }
    assert {m: i for m, i in bad.items() if i} == {}


def test_each_layer_imports_only_itself_and_the_layers_below() -> None:
    bad = []
    for m, imp in MODULES.items():
        own = layer(m)
        if own is None:
            continue
        for i in internal(imp):
            other = layer(i)
            if other is not None and other > own:
                bad.append(f"{m} ({LAYERS[own]}) imports {i} ({LAYERS[other]})")
    assert bad == []


def test_only_ui_imports_pygame() -> None:
    bad = [
        m
        for m, imp in MODULES.items()
        if any(i.split(".")[0] == "pygame" for i in imp) and not m.startswith("skeleton_exudyn.ui")
    ]
    assert bad == []


def test_only_ui_imports_moderngl() -> None:
    # the 3D view's OpenGL context lives in the ui layer, next to the window it draws into
    bad = [
        m
        for m, imp in MODULES.items()
        if any(i.split(".")[0] == "moderngl" for i in imp)
        and not m.startswith("skeleton_exudyn.ui")
    ]
    assert bad == []


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of a directed graph as a list of nodes (first = last), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for k in sorted(graph.get(n, ())):
            if state.get(k) == 1:
                return stack[stack.index(k) :] + [k]
            if k not in state and (c := visit(k)) is not None:
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)) is not None:
            return c
    return None


def test_no_import_cycles() -> None:
    # a package's __init__ importing its own modules is not a cycle of the design
    graph = {
        m: {i for i in internal(imp) if not m.startswith(i + ".") and i != m}
        for m, imp in MODULES.items()
    }
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


@pytest.mark.parametrize(
    ("graph", "cyclic"),
    [({"a": {"b"}, "b": {"c"}, "c": set()}, False), ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True)],
)
def test_the_cycle_finder_finds_cycles(graph: dict[str, set[str]], cyclic: bool) -> None:
    assert (find_cycle(graph) is not None) == cyclic


def test_relative_imports_are_resolved() -> None:
    path = ROOT / "track_builder" / "commands.py"
    assert "track_builder.track" in imports_of(path)


def test_imports_for_annotations_only_are_not_dependencies() -> None:
    # centerline and assembly name TrackSpec in annotations only; at run time they import
    # nothing of spec (the layout check that builds a CenterLine is track_builder.layout)
    for name in ("centerline.py", "assembly.py"):
        imported = imports_of(ROOT / "track_builder" / name)
        assert "track_builder.spec" not in imported
        assert "track_builder.spec" in {
            f"track_builder.{n.module}"
            for n in ast.walk(ast.parse((ROOT / "track_builder" / name).read_text()))
            if isinstance(n, ast.ImportFrom) and n.module == "spec"
        }


def package_graph(root: Path, package: str, *, typing: bool) -> dict[str, set[str]]:
    """Module -> the modules of ``package`` (under ``root``) it imports; imports for
    annotations only (``if TYPE_CHECKING:``) counted with ``typing``."""
    mods = {
        module_name(p, root): imports_of(p, typing=typing, root=root)
        for p in sorted((root / package).rglob("*.py"))
    }
    return {
        m: {i for i in imp if i in mods and i != m and not m.startswith(i + ".")}
        for m, imp in mods.items()
    }


def test_no_import_cycles_inside_track_builder_counting_annotations() -> None:
    # inside track_builder an import for annotations only counts too: a module that needs
    # another's type while that one needs it at run time is one concern cut in two (the
    # spec parser checked layouts with centerline/assembly, which name TrackSpec)
    graph = package_graph(ROOT, "track_builder", typing=True)
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph) or [])


def test_the_annotation_rule_finds_the_old_spec_centerline_cycle(tmp_path: Path) -> None:
    pkg = tmp_path / "track_builder"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "spec.py").write_text(
        "def check_layout(spec):\n    from .centerline import CenterLine\n\n"
        "    return CenterLine(spec)\n"
    )
    (pkg / "centerline.py").write_text(
        "from typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    from .spec import TrackSpec\n"
        "\n\nclass CenterLine:\n    def __init__(self, spec: TrackSpec) -> None:\n"
        "        self.spec = spec\n"
    )
    assert find_cycle(package_graph(tmp_path, "track_builder", typing=False)) is None
    assert find_cycle(package_graph(tmp_path, "track_builder", typing=True)) == [
        "track_builder.centerline",
        "track_builder.spec",
        "track_builder.centerline",
    ]
