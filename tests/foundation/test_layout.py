"""The package's layout: one folder per stage, each saying what it owns; imports that go
one way; and one sample builder, which no other module re-implements."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "paad_data"
STAGES = ("recording", "align", "render", "sample", "health", "extraction", "store",
          "interop", "splitting", "model", "replay", "deploy", "viz", "synth")


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    for path in sorted((ROOT / "cli").glob("*.py")):
        name = "paad_data.cli" if path.stem == "__init__" else f"paad_data.cli.{path.stem}"
        found[name] = path
    return found


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Every paad_data module ``path`` imports, at any depth (lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module not in modules:
                continue
            subs = {f"{node.module}.{a.name}" for a in node.names}
            named = subs & set(modules)
            out |= named if named else {node.module}
            if len(named) < len(subs):
                out.add(node.module)
    return out


def test_no_import_cycles() -> None:
    modules = _modules()
    graph = {name: _imports(path, modules) - {name} for name, path in modules.items()}
    # A package's __init__ re-exporting its own modules is not a cycle of the flow.
    for name, deps in graph.items():
        graph[name] = {d for d in deps if not (name.startswith(d + ".")
                                               and modules[d].name == "__init__.py")}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert cycles == []


@pytest.mark.parametrize("stage", STAGES)
def test_every_stage_says_what_it_owns(stage: str) -> None:
    init = PACKAGE / stage / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
    assert doc is not None and len(doc.split()) >= 12, stage
    assert f"`{stage}/`" in (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")


# What only the sample stage (and the pure aligner under it) may do; (pattern, what).
ONLY_IN_SAMPLE = [
    (r"\bStampTracker\(", "stamp tracking"),
    (r"\bcamera_from_info\(", "camera intrinsics"),
    (r"\bresolve_camera_info\(", "the CameraInfo topic"),
    (r"\bresolve_topic\(", "role-to-topic mapping"),
    (r"\.autonomous_value\b", "drive-mode detection"),
    (r"\bRawReader\(", "reading messages' bytes"),
    (r"\brender_path_image\(", "drawing the path image"),
]
ALLOWED = {
    # render/ defines the drawing; model/mirror.py redraws a mirrored row; interop draws
    # the published format's plans; extract/shard.py names the setting in an error text.
    r"\brender_path_image\(": ("paad_data/render/", "paad_data/model/mirror.py",
                               "paad_data/interop/"),
    r"\.autonomous_value\b": ("paad_data/extraction/shard.py",),
}


@pytest.mark.parametrize(("pattern", "what"), ONLY_IN_SAMPLE)
def test_only_the_sample_stage_builds_datapoints(pattern: str, what: str) -> None:
    allowed = ("paad_data/sample/", "paad_data/align/", *ALLOWED.get(pattern, ()))
    offenders = []
    for path in sorted([*PACKAGE.rglob("*.py"), *(ROOT / "cli").glob("*.py")]):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(allowed) or rel.startswith("paad_data/synth/"):
            continue
        if re.search(pattern, path.read_text(encoding="utf-8")):
            offenders.append(rel)
    assert offenders == [], f"{what} outside the sample stage"
