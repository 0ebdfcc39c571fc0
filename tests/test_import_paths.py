"""One import path per public name (docs/design.md, "Import paths").

- Every ``from sb3_ocean.x import name`` (and ``alias.name`` on an imported package module) in the
  package, the tests, the examples, the benchmarks, research/ and the docs' Python reads the name where
  it lives: the module that defines it, or its package when the package's ``__init__`` imports it
  from a module of its own.
- No module's ``__all__`` lists a name it takes from elsewhere.
- The 0.1.0 import paths of names that moved since (:data:`MOVED_SINCE_0_1_0`) still work, warn with
  the new path, and give the very object found there.
"""

from __future__ import annotations

import ast
import importlib
import re
import warnings
from functools import cache
from pathlib import Path

import pytest
from test_layers import imported_roots, layer_of

from sb3_ocean.deprecation import MOVED_ATTRIBUTE, moved_names

ROOT = Path(__file__).resolve().parents[1]
PYTHON_FOLDERS = ("sb3_ocean", "tests", "examples", "benchmarks", "research")
#: The docs' Markdown; the CHANGELOG names old paths on purpose.
MARKDOWN = sorted(
    p
    for p in [
        *ROOT.glob("*.md"),
        *ROOT.glob("docs/**/*.md"),
        *ROOT.glob("examples/*.md"),
        *ROOT.glob("research/**/*.md"),
    ]
    if p.name != "CHANGELOG.md"
)

NETCDF = "sb3_ocean.ocean.netcdf"
#: Old path (module, as of 0.1.0) -> name -> the module that holds the name now. The modules declare the
#: same with :func:`sb3_ocean.deprecation.moved_names`; the test below checks that the two agree.
MOVED_SINCE_0_1_0: dict[str, dict[str, str]] = {
    "sb3_ocean.ocean.io": {
        **dict.fromkeys(
            (
                "CELSIUS_UNITS", "KELVIN_OFFSET", "KELVIN_UNITS", "NOMINAL_START", "SCENARIO_FORMAT",
                "SCENARIO_FORMAT_ATTR", "SCENARIO_FORMAT_VERSION", "SST_ALIASES", "SST_RANGE_C",
                "SST_STANDARD_NAMES", "ReadOptions", "Source", "convert", "infer_season", "read_scenario",
                "write_scenario",
            ),
            NETCDF,
        ),
        "Box": "sb3_ocean.ocean.regrid",
    },
    "sb3_ocean.experiments.evaluation": dict.fromkeys(
        (
            "METRICS", "SCENARIO_CACHE_SIZE", "AssimilationEvaluation", "AssimilationEvaluator",
            "MetricSummary", "PlannerFactory", "ScenarioScore", "bind_policy", "episode_seed",
            "eval_scenarios", "evaluate_assimilation",
        ),
        "sb3_ocean.evaluation",
    ),
    "sb3_ocean.experiments": {
        **dict.fromkeys(
            (
                "METRICS", "AssimilationEvaluation", "AssimilationEvaluator", "MetricSummary",
                "ScenarioScore", "bind_policy", "episode_seed", "eval_scenarios", "evaluate_assimilation",
            ),
            "sb3_ocean.evaluation",
        ),
        "ALGORITHMS": "sb3_ocean.registry",
    },
    "sb3_ocean.experiments.grid": {"ALGORITHMS": "sb3_ocean.registry"},
    "sb3_ocean.experiments.reproduce": dict.fromkeys(
        ("EPISODE_STEPS", "RUN_FORMAT", "VARIANTS", "TrainRun", "finished_run", "train_run"),
        "sb3_ocean.experiments.training",
    ),
    "sb3_ocean.assimilation.ensemble": dict.fromkeys(
        ("EnsembleSequentialAnalysis", "sequential_analysis"), "sb3_ocean.assimilation.ensemble_sequential"
    ),
    "sb3_ocean.experiments.demo": {
        "VALIDATION_START": "sb3_ocean.ocean.generator",
        **dict.fromkeys(
            ("SIGNIFICANCE_LEVEL", "VERDICTS", "Comparison", "compare", "critical_t", "verdict_of"),
            "sb3_ocean.experiments.statistics",
        ),
        **dict.fromkeys(("plot_paths", "plot_rmse", "plot_training"), "sb3_ocean.experiments.figures"),
    },
    "sb3_ocean.common.callbacks": dict.fromkeys(
        (
            "LATEST_MARKER", "MARKER_VERSION", "Checkpoint", "ResumableCheckpointCallback", "load_checkpoint",
            "mark_last_transitions_truncated",
        ),
        "sb3_ocean.common.checkpoints",
    ),
    "sb3_ocean.envs.core": dict.fromkeys(
        ("SurveyRuntime", "SurveyViews", "resolve_config", "sample_dict"), "sb3_ocean.envs.runtime"
    ),
    "sb3_ocean.envs.config": {"HEADING_STEP_DEG": "sb3_ocean.envs.kinematics"},
    "sb3_ocean.envs.rewards": {"HEADING_CHANGES_DEG": "sb3_ocean.envs.kinematics"},
    "sb3_ocean.envs.survey": {
        **dict.fromkeys(("N_ACTIONS", "N_HEADINGS", "NEXT_HEADING"), "sb3_ocean.envs.kinematics"),
        **dict.fromkeys(
            ("check_starts", "legal_start_cells", "pack_starts", "wet_stencil"), "sb3_ocean.envs.starts"
        ),
    },
    "sb3_ocean.planners.moves": dict.fromkeys(
        ("STRAIGHT", "FleetState", "Moves", "advance"), "sb3_ocean.envs.kinematics"
    ),
    "sb3_ocean.ocean.generator": {
        **dict.fromkeys(
            ("ar1_frames", "gaussian_random_field", "separable_random_field"), "sb3_ocean.ocean.random_fields"
        ),
        **dict.fromkeys(
            (
                "DEFAULT_TWIN", "ERROR_MODELS", "MAX_DISPLACEMENT_CELLS", "TWIN_PRESETS", "TWINS",
                "WARP_MARGIN_CELLS", "ErrorModel", "displace", "displacement_fields",
            ),
            "sb3_ocean.ocean.twins",
        ),
    },
}  # fmt: skip
OLD_NEW = [(old, name, new) for old, names in MOVED_SINCE_0_1_0.items() for name, new in names.items()]


# -- where names live ----------------------------------------------------------------------------------


def module_file(module: str) -> Path | None:
    path = ROOT.joinpath(*module.split("."))
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return path.with_suffix(".py") if path.with_suffix(".py").is_file() else None


@cache
def provided(module: str) -> frozenset[str]:
    """Names ``module`` provides at their home: those it defines at top level, its submodules, and for a
    package, the names its ``__init__`` imports from modules inside the package."""
    path = module_file(module)
    assert path is not None, module
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node in tree.body:
            names.add(node.name)
    for node in [
        n for top in tree.body if not isinstance(top, ast.FunctionDef | ast.ClassDef) for n in ast.walk(top)
    ]:
        if isinstance(node, ast.Assign):
            names.update(t.id for target in node.targets for t in ast.walk(target) if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)  # defined under an if/try at top level
        elif path.name == "__init__.py" and isinstance(node, ast.ImportFrom) and node.level == 0:
            if (node.module or "").startswith(module + "."):
                names.update(alias.asname or alias.name for alias in node.names)
    if path.name == "__init__.py":
        names.update(
            p.stem for p in path.parent.iterdir() if p.suffix == ".py" or (p / "__init__.py").is_file()
        )
    return frozenset(names)


def misplaced_imports(source: str) -> list[str]:
    """``module.name`` for every package name that ``source`` imports from a module it does not live in."""
    tree = ast.parse(source)
    found, aliases = [], {}
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.ImportFrom)
            and node.level == 0
            and (node.module or "").startswith("sb3_ocean")
        ):
            if module_file(node.module) is None:
                found.append(f"{node.module} (no such module)")
                continue
            for alias in node.names:
                if module_file(f"{node.module}.{alias.name}") is not None:
                    aliases[alias.asname or alias.name] = f"{node.module}.{alias.name}"
                elif alias.name != "*" and alias.name not in provided(node.module):
                    found.append(f"{node.module}.{alias.name}")
        elif isinstance(node, ast.Import):
            aliases.update(
                {a.asname: a.name for a in node.names if a.asname and a.name.startswith("sb3_ocean.")}
            )
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and not node.attr.startswith("__")
            and node.attr not in provided(aliases[node.value.id])
        ):
            found.append(f"{aliases[node.value.id]}.{node.attr}")
    return found


def python_sources() -> list[tuple[str, str]]:
    """(where, Python source) of every Python file of the project and every Python snippet of its docs."""
    sources = []
    for folder in PYTHON_FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name != Path(__file__).name:  # this file reads the old paths on purpose
                sources.append((str(path.relative_to(ROOT)), path.read_text(encoding="utf-8")))
    for path in MARKDOWN:
        text = path.read_text(encoding="utf-8")
        snippets = re.findall(r"```python\n(.*?)```", text, re.S)
        snippets += [
            m.group(0).strip("`") for m in re.finditer(r"`from sb3_ocean[\w.]* import [\w, ]+`", text)
        ]
        sources.extend((str(path.relative_to(ROOT)), snippet) for snippet in snippets)
    return sources


def test_the_checker_catches_misplaced_imports():
    assert misplaced_imports("from sb3_ocean.experiments.evaluation import AssimilationEvaluator\n") == [
        "sb3_ocean.experiments.evaluation.AssimilationEvaluator"
    ]
    assert misplaced_imports("from sb3_ocean.envs.survey import Survey, wet_stencil\n") == [
        "sb3_ocean.envs.survey.wet_stencil"
    ]
    assert misplaced_imports("from sb3_ocean.experiments import demo\ndemo.critical_t(3)\n") == [
        "sb3_ocean.experiments.demo.critical_t"
    ]
    assert misplaced_imports("import sb3_ocean.ocean.generator as g\ng.TWINS\n") == [
        "sb3_ocean.ocean.generator.TWINS"
    ]
    assert misplaced_imports("from sb3_ocean.nowhere import x\n") == ["sb3_ocean.nowhere (no such module)"]
    # At home: the defining module, a package exporting its own module's name, a submodule, the root.
    assert misplaced_imports("from sb3_ocean.envs.starts import wet_stencil\n") == []
    assert misplaced_imports("from sb3_ocean.evaluation import AssimilationEvaluator\n") == []
    assert misplaced_imports("from sb3_ocean.experiments import demo\ndemo.run_demo\n") == []
    assert misplaced_imports("from sb3_ocean import D3RQN, envs\n") == []


@pytest.mark.parametrize("where, source", python_sources(), ids=lambda v: v if "\n" not in v else "")
def test_names_are_imported_where_they_live(where, source):
    assert misplaced_imports(source) == [], where


ROLE = re.compile(r":(?:mod|func|class|data|meth|attr|exc|obj):`~?(sb3_ocean(?:\.\w+)+)`")


def misplaced_references(text: str) -> list[str]:
    """Sphinx cross-references (``:func:`sb3_ocean.x.name```) to a name at a module it does not live in."""
    found = []
    for match in ROLE.finditer(text):
        parts = match.group(1).split(".")
        depth = max(i for i in range(1, len(parts) + 1) if module_file(".".join(parts[:i])) is not None)
        module, rest = ".".join(parts[:depth]), parts[depth:]
        if rest and rest[0] not in provided(module):
            found.append(match.group(1))
    return found


def test_the_reference_checker_catches_misplaced_references():
    assert misplaced_references(
        ":func:`~sb3_ocean.ocean.io.read_scenario` and :mod:`sb3_ocean.ocean.io`"
    ) == ["sb3_ocean.ocean.io.read_scenario"]
    assert (
        misplaced_references(":func:`sb3_ocean.ocean.netcdf.read_scenario`, :class:`sb3_ocean.planning.Plan`")
        == []
    )
    assert misplaced_references(":meth:`sb3_ocean.planning.VesselStart.parse`") == []


@pytest.mark.parametrize(
    "path",
    [
        p
        for folder in PYTHON_FOLDERS
        for p in sorted((ROOT / folder).rglob("*.py"))
        if p.name != Path(__file__).name
    ],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_docstring_references_name_where_the_names_live(path):
    assert misplaced_references(path.read_text(encoding="utf-8")) == []


def exported(module: str) -> list[str]:
    """The ``__all__`` of a package module, read from its source."""
    path = module_file(module)
    assert path is not None
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value is not None:
                return list(ast.literal_eval(node.value))
    return []


def package_modules() -> list[str]:
    package = ROOT / "sb3_ocean"
    return [
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in sorted(package.rglob("*.py"))
    ]


@pytest.mark.parametrize("module", package_modules())
def test_no_module_exports_a_name_that_lives_elsewhere(module):
    assert [name for name in exported(module) if name not in provided(module)] == []


@pytest.mark.parametrize(
    "path",
    [p for folder in ("sb3_ocean", "tests") for p in sorted((ROOT / folder).rglob("*.py"))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_neither_the_package_nor_the_tests_import_research(path):
    # research/ reads the package (and the tests' toy env); nothing reads research/.
    assert "research" not in imported_roots(path.read_text(encoding="utf-8"))


# -- the 0.1.0 paths of moved names ---------------------------------------------------------------------


@pytest.mark.parametrize("old, name, new", OLD_NEW, ids=[f"{o}.{n}" for o, n, _ in OLD_NEW])
def test_a_moved_0_1_0_name_warns_with_its_new_path_and_is_the_same_object(old, name, new):
    module = importlib.import_module(old)
    with pytest.warns(
        DeprecationWarning, match=rf"{re.escape(old)}\.{name} has moved: import it from {re.escape(new)}"
    ):
        value = getattr(module, name)  # what `from old import name` does
    assert value is getattr(importlib.import_module(new), name)
    assert name in provided(new) and name not in exported(old)
    # The new home is no higher in the layers than the old one, so the shim adds no upward import.
    assert layer_of(new)[1] <= layer_of(old)[1]


def test_from_import_of_a_moved_name_warns_at_the_importing_line():
    with pytest.warns(DeprecationWarning) as caught:
        exec("from sb3_ocean.ocean.io import read_scenario", {"__name__": "user_code"})
    assert caught[0].filename == "<string>"  # attributed to the user's import, not to the shim


def test_the_modules_declare_exactly_the_moved_names_of_the_table():
    declared = {}
    for module in package_modules():
        if module.endswith("__main__"):
            continue  # runs the command line
        moved = vars(importlib.import_module(module)).get(MOVED_ATTRIBUTE)
        if moved:
            declared[module] = moved
    assert declared == MOVED_SINCE_0_1_0


def test_star_imports_and_the_modules_own_code_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        exec("from sb3_ocean.envs.survey import *", {})
        from sb3_ocean.envs.survey import Survey  # a name that lives there

        assert Survey.__module__ == "sb3_ocean.envs.survey"


def test_moved_names_refuses_a_name_the_module_still_exports(monkeypatch):
    import sys
    import types

    module = types.ModuleType("sb3_ocean_fake_module")
    module.__all__ = ["kept"]
    monkeypatch.setitem(sys.modules, module.__name__, module)
    with pytest.raises(ValueError, match=r"lists moved names: \['kept'\]"):
        moved_names(module.__name__, {"kept": "sb3_ocean.registry"})
    moved_names(module.__name__, {"ALGORITHMS": "sb3_ocean.registry"})
    with pytest.warns(DeprecationWarning, match="sb3_ocean_fake_module.ALGORITHMS has moved"):
        assert module.ALGORITHMS is importlib.import_module("sb3_ocean.registry").ALGORITHMS
    with pytest.raises(AttributeError):
        module.missing  # noqa: B018
