"""The lab machine runs only the app and the analyst only reports: those packages must import
without torch, pyrender or the rig code; and the model package must not pull torch in on import."""

import subprocess
import sys

import pytest

HEAVY = ["torch", "pyrender", "librosa", "OpenGL", "model.rigs.rig", "model.rigs.ict", "PyQt6"]


@pytest.mark.parametrize("package,allowed", [
    ("study_app", {"PyQt6"}), ("analysis", set()), ("model", {"model.rigs.rig", "model.rigs.ict"}), ("stimuli", set()),
    ("stimuli.bundle", set()),  # the manifest/key readers the app and the analysis use
    ("analysis.report", set()), ("analysis.observers", set()), ("analysis.power", set()),
    ("study_app.simulate", set()),  # the input-plan format, without Qt
    ("analysis.plan", set()), ("stimuli.design", set()),  # the analysis plan, from the study file alone
    ("analysis.paradigms.ab", set()), ("analysis.paradigms.simulate", set()),
])
def test_import_is_light(package, allowed):
    code = (f"import sys, {package}; assert 'numpy' not in sys.modules or {package!r} != 'stimuli.bundle'; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(filter(None, out.stdout.strip().split(",")))
    assert loaded <= allowed, f"importing {package} loaded {loaded - allowed}"


# model's wings, bottom first: a module may import from its own wing and from lower ones only
WING_LEVEL = {"tracks": 1, "rigs": 2, "data": 3, "fitting": 4, "speech": 4}
BASE = {"shapes", "provenance", "datadir"}  # below every wing: what they all need


def _model_imports():
    """(importing module, imported module) for every import inside model/, relative ones
    resolved, function-level ones included."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for path in sorted((root / "model").rglob("*.py")):
        name = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    target = f"{base}.{node.module}" if node.module else base
                    targets = [target] if node.module else [f"{base}.{a.name}" for a in node.names]
                else:
                    targets = [node.module] if node.module else []
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t == "model" or t.startswith("model."):
                    yield name, t


def _level(module: str):
    parts = module.split(".")
    if len(parts) == 1:
        return None  # model itself (its __init__ and __main__ sit above everything)
    if parts[1] in WING_LEVEL:
        return WING_LEVEL[parts[1]], parts[1]
    if parts[1] in BASE:
        return 0, parts[1]
    return None


def test_model_wings_import_downwards_only_and_without_cycles():
    import graphlib

    bad, graph = [], {}
    for src, dst in _model_imports():
        graph.setdefault(src, set()).add(dst)
        s, d = _level(src), _level(dst)
        if s is None or d is None or s[1] == d[1] or s[0] == d[0] == 0:  # the base modules may use each other
            continue
        if d[0] >= s[0]:  # upwards, or across: fitting and speech do not import each other
            bad.append(f"{src} imports {dst}")
    assert not bad, "imports against the wings' order: " + "; ".join(bad)
    assert {m for m in graph if _level(m)} and len(graph) > 30
    graphlib.TopologicalSorter({k: {v for v in vs if v in graph and v != k} for k, vs in graph.items()
                                if k not in ("model", "model.__main__")}).prepare()  # raises on a cycle


def test_model_holds_only_its_wings_and_a_few_modules_with_reasons():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "model"
    loose = sorted(p.stem for p in root.glob("*.py"))
    assert loose == ["__init__", "__main__", "datadir", "provenance", "shapes"]
    for stem in ("datadir", "provenance", "shapes"):
        assert "belongs to no wing" in (root / f"{stem}.py").read_text().split('"""')[1], stem
    assert sorted(p.name for p in root.iterdir() if p.is_dir() and p.name != "__pycache__") == sorted(WING_LEVEL)


def test_conventions_use_the_standard_library_only():
    """conventions (with the test types' declarations) is the base every package imports: it may
    import nothing outside the standard library and itself."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    outside = []
    for path in sorted((root / "conventions").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "conventions":
                    outside.append(f"{path.relative_to(root)}: {name}")
    assert outside == []
