"""Import rules of the source tree, checked statically (ast) so the check is fast.

* ``track_builder`` imports nothing of ``skeleton_exudyn``;
* inside ``skeleton_exudyn`` each layer imports only itself and the layers below it
  (core < model < solvers < control < run < studies < analysis < ui < envs < cli), so
  ``model`` and ``solvers`` import nothing of ``run``, ``analysis``, ``ui`` or ``cli``;
  ``studies`` (what simulates many descents: the sweep runner, bands, calibration, the line
  optimizer) sits on ``run`` (scenes and the one run loop, ``run.session``) and below
  ``analysis`` (which reads run logs only); ``envs`` (the Gymnasium environment) sits above
  ``ui`` because its ``rgb_array`` frames are the play renderer's (``ui.offscreen``), and below
  ``cli``;
* ``studies`` is imported by ``cli`` (the commands that start studies) and by ``analysis`` only
  for reading a study's results: an ``analysis`` module may import a ``studies`` module only if
  that module does not reach the run loop (``run.session``) through its imports, so
  ``analysis`` never simulates through the studies layer; ``ui`` and ``envs`` import none of it;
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


def internal_graph() -> dict[str, set[str]]:
    """Module -> the modules of this source tree it imports."""
    return {m: internal(imp) for m, imp in MODULES.items()}


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports from a layer into a layer above it (the back-arrows)."""
    bad = []
    for m, imp in graph.items():
        own = layer(m)
        if own is None:
            continue
        for i in sorted(imp):
            other = layer(i)
            if other is not None and other > own:
                bad.append(f"{m} ({LAYERS[own]}) imports {i} ({LAYERS[other]})")
    return bad


def test_each_layer_imports_only_itself_and_the_layers_below() -> None:
    assert layer_violations(internal_graph()) == []


RUN_LOOP = "skeleton_exudyn.run.session"
"""The one run loop: every simulation goes through it (``run_scene``, ``make_stepper``)."""
STUDIES_IMPORTERS = ("studies", "analysis", "cli")
"""Layers that may import ``studies`` (``analysis`` only what does not reach the run loop)."""


def reaches(graph: dict[str, set[str]], start: str, target: str) -> bool:
    """True if ``start`` imports ``target`` directly or through other modules."""
    seen, todo = set(), [start]
    while todo:
        n = todo.pop()
        if n == target:
            return True
        if n not in seen:
            seen.add(n)
            todo.extend(graph.get(n, ()))
    return False


def studies_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports of ``studies`` that the studies rule refuses (see the module docstring)."""
    bad = []
    for m, imp in graph.items():
        own = layer(m)
        if own is None or LAYERS[own] == "studies":
            continue
        for i in sorted(imp):
            if layer(i) is None or LAYERS[layer(i)] != "studies":
                continue
            if LAYERS[own] not in STUDIES_IMPORTERS:
                bad.append(f"{m} ({LAYERS[own]}) imports {i}: only {STUDIES_IMPORTERS} may")
            elif LAYERS[own] == "analysis" and reaches(graph, i, RUN_LOOP):
                bad.append(f"{m} (analysis) imports {i}, which reaches the run loop {RUN_LOOP}")
    return bad


def test_studies_are_imported_by_the_commands_and_read_by_analysis_only() -> None:
    graph = internal_graph()
    assert RUN_LOOP in graph
    assert studies_violations(graph) == []
    # the rule has something to hold: the sweep runner simulates, analysis reads its results
    assert reaches(graph, "skeleton_exudyn.studies.sweep", RUN_LOOP)
    assert "skeleton_exudyn.studies.sweep_store" in graph["skeleton_exudyn.analysis.sweep_report"]


def _fake(edges: dict[str, set[str]]) -> dict[str, set[str]]:
    """A fake import graph over this tree's layers (prefix ``skeleton_exudyn.``)."""
    full = {
        f"skeleton_exudyn.{m}": {f"skeleton_exudyn.{i}" for i in imp} for m, imp in edges.items()
    }
    for imp in list(full.values()):
        for i in imp:
            full.setdefault(i, set())
    return full


def test_the_rules_catch_a_back_arrow_into_studies() -> None:
    # the run loop importing the sweep runner: a back-arrow from run into studies
    graph = _fake({"run.session": {"studies.sweep"}, "studies.sweep": {"run.scene"}})
    assert layer_violations(graph) == [
        "skeleton_exudyn.run.session (run) imports skeleton_exudyn.studies.sweep (studies)"
    ]
    assert len(studies_violations(graph)) == 1
    # studies reaching up into analysis (the band ranking with the sweep report's fit)
    up = _fake({"studies.band": {"analysis.sweep_report"}})
    assert len(layer_violations(up)) == 1


def test_the_studies_rule_catches_analysis_simulating_through_studies() -> None:
    chain = {
        "studies.sweep": {"studies.sweep_worker", "studies.sweep_store"},
        "studies.sweep_worker": {"run.session"},
        "studies.sweep_store": {"studies.sweep_file"},
        "studies.sweep_file": {"run.scene"},
    }
    reader = _fake({**chain, "analysis.sweep_report": {"studies.sweep_store"}})
    assert studies_violations(reader) == []
    runner = _fake({**chain, "analysis.band": {"studies.sweep"}})  # through sweep_worker
    assert studies_violations(runner) == [
        "skeleton_exudyn.analysis.band (analysis) imports skeleton_exudyn.studies.sweep, which "
        "reaches the run loop skeleton_exudyn.run.session"
    ]
    view = _fake({**chain, "ui.play": {"studies.sweep_store"}})  # above, but not an importer
    assert len(studies_violations(view)) == 1 and layer_violations(view) == []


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
