"""The lab machine runs only the app and the analyst only reports: those packages must import
without torch, pyrender or the rig code; and the model package must not pull torch in on import."""

import subprocess
import sys

import pytest

HEAVY = ["torch", "pyrender", "librosa", "OpenGL", "model.rigs.rig", "model.rigs.ict", "PyQt6"]


@pytest.mark.parametrize("package,allowed", [
    ("study_app", {"PyQt6"}), ("analysis", set()), ("model", {"model.rigs.rig", "model.rigs.ict"}), ("stimuli", set()),
    ("stimuli.bundle.manifest", set()),  # the manifest/key readers the app and the analysis use
    ("analysis.report.write", set()), ("analysis.simulation.observers", set()), ("analysis.simulation.power", set()),
    ("study_app.protocol.input_plan", set()), ("study_app.protocol", set()),  # without Qt
    ("analysis.report.analysis_plan", set()),  # the analysis plan, from the study file alone
    ("stimuli.design.overview", set()),
    ("analysis.judged.paradigms.ab", set()), ("analysis.simulation.judges", set()),
])
def test_import_is_light(package, allowed):
    code = (f"import sys, {package}; assert 'numpy' not in sys.modules or {package!r} != 'stimuli.bundle.manifest'; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(filter(None, out.stdout.strip().split(",")))
    assert loaded <= allowed, f"importing {package} loaded {loaded - allowed}"


# each package's wings, bottom first: a module may import from its own wing and from lower ones
# only (level 0: the base modules every wing needs, which may use each other). Modules at the
# package's top level sit at their own level; "__init__" (the package itself) is above all.
LEVELS = {
    "model": {"shapes": 0, "provenance": 0, "datadir": 0, "tracks": 1, "rigs": 2, "data": 3, "fitting": 4,
              "speech": 4, "__main__": 5},
    "stimuli": {"paradigms": 0, "cache": 0, "bundle": 1, "rendering": 2, "design": 3, "composition": 4,
                "build_plan": 5, "assemble": 5, "preview": 5, "synthetic": 5, "build": 6, "__main__": 7},
    "study_app": {"protocol": 1, "desktop": 2, "online": 2, "__main__": 3},
    "analysis": {"stats": 0, "apa": 0, "metrics": 1, "scoring": 1, "models": 2, "judged": 3, "simulation": 4,
                 "sensitivity": 5, "robustness": 5, "results": 6, "report": 7, "__main__": 8},
}
#: what a package may import of another (besides conventions, which every package may import):
#: the app and the analysis read the bundle's formats; the analysis replays logs through the
#: protocol wing and plans from the study's design; the timing harness writes its index clips
#: with the build's encoder
CROSS = {
    "study_app": ("stimuli.bundle", "study_app.desktop.timing -> stimuli.rendering.encode"),
    "analysis": ("stimuli.bundle", "stimuli.paradigms", "stimuli.design.overview", "study_app.protocol",
                 "analysis.metrics.rig -> model"),
    "stimuli": ("model",), "model": (),
}
WING_LEVEL = {k: v for k, v in LEVELS["model"].items() if v and k != "__main__"}  # model's wings


def _imports(package: str):
    """(importing module, imported module) for every import inside ``package``, relative ones
    resolved, function-level ones included."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for path in sorted((root / package).rglob("*.py")):
        name = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        parent = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = parent.rsplit(".", node.level - 1)[0] if node.level > 1 else parent
                    targets = [f"{base}.{node.module}"] if node.module else [f"{base}.{a.name}" for a in node.names]
                else:
                    targets = [node.module] if node.module else []
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            yield from ((name, t) for t in targets)


def _level(package: str, module: str):
    parts = module.split(".")
    if len(parts) == 1:
        return None  # the package itself sits above everything
    return LEVELS[package].get(parts[1]), parts[1]


@pytest.mark.parametrize("package", sorted(LEVELS))
def test_wings_import_downwards_only_and_without_cycles(package):
    import graphlib

    bad, graph = [], {}
    for src, dst in _imports(package):
        if dst.split(".")[0] != package:
            continue
        s, d = _level(package, src), _level(package, dst)
        if s is not None and d is not None and s[1] != d[1]:
            graph.setdefault(s[1], set()).add(d[1])
        if s is None or d is None or s[1] == d[1] or s[0] == d[0] == 0:  # the base modules may use each other
            continue
        if s[0] is None or d[0] is None:
            bad.append(f"{src} or {dst} is in no wing")
        elif d[0] >= s[0]:  # upwards, or across (desktop and online, fitting and speech)
            bad.append(f"{src} imports {dst}")
    assert not bad, "imports against the wings' order: " + "; ".join(bad)
    assert len(graph) >= 3
    graphlib.TopologicalSorter(graph).prepare()  # the wings' graph: raises on a cycle


@pytest.mark.parametrize("package", sorted(LEVELS))
def test_packages_import_each_other_one_way_and_only_what_they_may(package):
    bad = []
    for src, dst in _imports(package):
        top = dst.split(".")[0]
        if top == package or top not in LEVELS:
            continue
        allowed = [a for a in CROSS[package] if "->" not in a] + [
            a.split(" -> ")[1] for a in CROSS[package] if "->" in a and a.split(" -> ")[0] == src]
        if not any(dst == a or dst.startswith(a + ".") for a in allowed):
            bad.append(f"{src} imports {dst}")
    assert bad == []


def test_the_check_finds_an_upward_import():
    assert _level("analysis", "analysis.scoring.table")[0] < _level("analysis", "analysis.models.lmm")[0]
    assert _level("study_app", "study_app.desktop.app")[0] == _level("study_app", "study_app.online.server")[0]
    assert _level("stimuli", "stimuli.bundle.manifest")[0] < _level("stimuli", "stimuli.design.study")[0]


@pytest.mark.parametrize("package", ["stimuli", "study_app", "analysis"])
def test_each_wing_has_a_docstring_that_names_its_modules(package):
    """A newcomer sees the architecture from the folder tree: each wing says what it holds."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / package
    wings = [p for p in root.iterdir() if p.is_dir() and (p / "__init__.py").exists()]
    assert {p.name for p in wings} == {k for k, v in LEVELS[package].items() if (root / k).is_dir()}
    for wing in wings:
        if wing.name == "paradigms":  # a plugin registry: its modules are the types its PLUGINS lists
            continue
        doc = ast.get_docstring(ast.parse((wing / "__init__.py").read_text())) or ""
        modules = sorted(p.stem for p in wing.glob("*.py") if not p.stem.startswith("_"))
        missing = [m for m in modules if m not in doc]
        assert doc and not missing, f"{wing.name}: its docstring names none of {missing}"
    loose = sorted(p.stem for p in root.glob("*.py") if p.stem != "__init__")
    assert all(m in LEVELS[package] for m in loose), loose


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
