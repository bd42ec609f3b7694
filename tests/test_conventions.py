"""Conventions a newcomer expects (issue 17, item 5): ``--version``, ``python -m ct_pin``, help
on every argument, the viewer installed as ``ct_pin.viz`` (never a top-level ``viz``), LICENSE
and CITATION.cff."""

from __future__ import annotations

import argparse
import ast
import importlib
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

import ct_pin

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PAPER = (
    "Fuzzy Logic Force-Torque Feedback Controller For Multi-Drone Cooperative Transport With "
    "Offset CG"
)


def _cli() -> argparse.ArgumentParser:
    m = importlib.import_module("ct_pin.cli.main")
    if not m._EXTRA_COMMANDS:
        m._EXTRA_COMMANDS.extend(m._extra_commands())
    parser: argparse.ArgumentParser = m.build_parser()
    return parser


def _subparsers(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ("ct-pin",)
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subparsers(sub, (*path, name))


# ---------------------------------------------------------------------------- the command line
def test_version_prints_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    from ct_pin.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"ct-pin {ct_pin.__version__}"
    assert ct_pin.__version__ == PYPROJECT["project"]["version"]


def test_python_dash_m_ct_pin_is_the_cli(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(ROOT)
    ok = subprocess.run(
        [sys.executable, "-m", "ct_pin", "--version"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == f"ct-pin {ct_pin.__version__}"
    bad = subprocess.run(
        [sys.executable, "-m", "ct_pin", "no-such-command"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "usage: ct-pin" in bad.stderr


def test_every_argument_of_every_subcommand_has_help() -> None:
    missing = []
    seen = 0
    for path, parser in _subparsers(_cli()):
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
                continue
            seen += 1
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{' '.join(path)} {action.option_strings or action.dest}")
    assert seen > 30
    assert not missing, f"arguments without help: {missing}"
    names = {path[-1] for path, _ in _subparsers(_cli())}
    assert {"run", "plot", "compare", "replay", "export", "make-urdf", "bench"} <= names


def test_every_subcommand_has_a_help_line() -> None:
    for action in _cli()._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {c.dest: c.help for c in action._choices_actions}
            assert set(helps) == set(action.choices)
            assert all(helps.values()), helps


def test_bench_help_names_itself_ct_pin_bench(capsys: pytest.CaptureFixture[str]) -> None:
    from ct_pin.cli.main import main

    argv0 = sys.argv[0]
    with pytest.raises(SystemExit) as info:
        main(["bench", "--help"])
    assert info.value.code == 0
    assert capsys.readouterr().out.startswith("usage: ct-pin bench ")
    assert sys.argv[0] == argv0


# ---------------------------------------------------------------------------- packaging
def _package_folders() -> set[str]:
    """Every package under ct_pin/ (following the ct_pin/viz link), as dotted names."""
    found = set()
    for folder, dirs, files in os.walk(ROOT / "ct_pin", followlinks=True):
        dirs[:] = [d for d in dirs if d.isidentifier()]
        if "__init__.py" in files:
            found.add(".".join(Path(folder).relative_to(ROOT).parts))
    return found


def test_the_package_list_is_every_package_and_maps_viz() -> None:
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert set(setuptools["packages"]) == _package_folders()
    assert "ct_pin.viz" in setuptools["packages"]
    assert not any(p == "viz" or p.startswith("viz.") for p in setuptools["packages"])
    assert setuptools["package-dir"] == {"ct_pin.viz": "viz"}
    link = ROOT / "ct_pin" / "viz"
    assert link.is_symlink() and os.readlink(link) == os.path.join("..", "viz")
    assert link.resolve() == (ROOT / "viz").resolve()


def test_ct_pin_viz_is_the_viz_folder() -> None:
    import ct_pin.viz.plots
    import ct_pin.viz.replay

    assert Path(ct_pin.viz.plots.__file__).resolve() == (ROOT / "viz" / "plots.py").resolve()
    assert ct_pin.viz.replay.__name__ == "ct_pin.viz.replay"


def test_ct_pin_viz_imports_from_a_bare_checkout(tmp_path: Path) -> None:
    """With only the checkout on the path (no install: the editable finder is not consulted)."""
    code = (
        "import sys, importlib.util\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
        "import ct_pin.viz.plots as p\n"
        "print(p.__file__)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()).resolve() == (ROOT / "viz" / "plots.py").resolve()


def _imports_of(tree: ast.AST) -> Iterator[tuple[ast.stmt, str, bool]]:
    """(node, imported module, at module level) for every import statement."""
    top = set(map(id, getattr(tree, "body", [])))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node, alias.name, id(node) in top
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "ct_pin":
                for alias in node.names:
                    yield node, f"ct_pin.{alias.name}", id(node) in top
            else:
                yield node, node.module, id(node) in top


def _python_files(*folders: str) -> Iterator[Path]:
    for name in folders:
        yield from (p for p in (ROOT / name).rglob("*.py") if ".venv" not in p.parts)


def test_no_top_level_viz_imports_anywhere() -> None:
    bad = []
    for path in _python_files("ct_pin", "tests", "benchmarks", "examples", "viz"):
        if path.is_relative_to(ROOT / "ct_pin" / "viz"):
            continue  # the same files as viz/
        for node, module, _ in _imports_of(ast.parse(path.read_text())):
            if module == "viz" or module.startswith("viz."):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {module}")
    for doc in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        for k, line in enumerate(doc.read_text().splitlines(), 1):
            s = line.strip()
            if s.startswith(("from viz", "import viz")):
                bad.append(f"{doc.relative_to(ROOT)}:{k} {s}")
    assert not bad, bad


CORE = ("sim", "control", "plant", "model", "config", "signals", "spatial", "io", "jit", "errors")


def test_the_core_never_imports_the_viewer_and_the_rest_only_in_functions() -> None:
    """import-linter cannot see ``from ct_pin.viz.plots import x`` made inside a function in
    every case, nor whether an import is at module level: this checks both."""
    bad = []
    for path in _python_files("ct_pin"):
        rel = path.relative_to(ROOT / "ct_pin")
        if rel.parts[0] == "viz":
            continue
        core = rel.parts[0] in CORE or rel.stem in (*CORE, "api", "__init__")
        for node, module, top in _imports_of(ast.parse(path.read_text())):
            if module == "ct_pin.viz" or module.startswith("ct_pin.viz."):
                if core or top:
                    bad.append(f"ct_pin/{rel}:{node.lineno} {module}")
    assert not bad, bad


def test_import_linter_contracts_name_ct_pin_viz() -> None:
    contracts = PYPROJECT["tool"]["importlinter"]["contracts"]
    forbidden = [c for c in contracts if c["type"] == "forbidden" and "ct_pin.viz" in str(c)]
    assert forbidden and forbidden[0]["forbidden_modules"] == ["ct_pin.viz"]
    sources = set(forbidden[0]["source_modules"])
    assert {f"ct_pin.{m}" for m in CORE} | {"ct_pin.api"} <= sources
    assert PYPROJECT["tool"]["importlinter"]["root_packages"] == ["ct_pin"]


def _setuptools_ok() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    return int(setuptools.__version__.split(".")[0]) >= 77


@pytest.mark.skipif(not _setuptools_ok(), reason="needs setuptools>=77 (the test extras)")
def test_the_wheel_installs_ct_pin_viz_and_no_top_level_viz(tmp_path: Path) -> None:
    """Build the wheel offline from a copy of the sources, and import from it."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    shutil.copytree(ROOT / "ct_pin", src / "ct_pin", symlinks=True, ignore=ignore)
    shutil.copytree(ROOT / "viz", src / "viz", ignore=ignore)
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(src),
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            str(wheels),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = wheels.glob("ct_pin-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        top = z.read(next(n for n in names if n.endswith(".dist-info/top_level.txt"))).decode()
        site = tmp_path / "site"
        z.extractall(site)
    assert top.split() == ["ct_pin"]
    assert {n.split("/")[0] for n in names} == {
        "ct_pin",
        wheel.name.split("-py3")[0] + ".dist-info",
    }
    for module in ("__init__", "plots", "replay", "scene", "live"):
        assert f"ct_pin/viz/{module}.py" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    # the wheel's ct_pin.viz, with neither the checkout nor the editable install in the way
    code = (
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
        "import ct_pin.viz.plots as p, importlib.util\n"
        "print(p.__file__)\n"
        "print(importlib.util.find_spec('viz'))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    file, viz_spec = done.stdout.split()
    assert Path(file) == site / "ct_pin" / "viz" / "plots.py"
    assert viz_spec == "None"


# ---------------------------------------------------------------------------- LICENSE, citation
def test_license_is_bsd_3_clause_as_pyproject_says() -> None:
    text = (ROOT / "LICENSE").read_text()
    assert PYPROJECT["project"]["license"] == "BSD-3-Clause"
    assert text.startswith("BSD 3-Clause License")
    assert "Copyright (c) 2026, ct-pin developers" in text
    assert "Neither the name of the copyright holder" in text  # the third clause


def test_citation_cff_cites_the_software_and_the_paper() -> None:
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    assert {"message", "title", "authors"} <= set(cff)  # the keys CFF 1.2.0 requires
    assert cff["type"] == "software" and cff["version"] == ct_pin.__version__
    assert cff["license"] == PYPROJECT["project"]["license"]
    assert all("name" in a or "family-names" in a for a in cff["authors"])
    paper = cff["preferred-citation"]
    assert paper["title"] == PAPER
    assert [a["family-names"] for a in paper["authors"]] == ["Barawkar", "Kumar"]
    assert {"type", "title", "authors"} <= set(paper)
    for ref in cff.get("references", []):
        assert {"type", "title", "authors"} <= set(ref)
