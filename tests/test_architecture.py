"""The layers of the house: the import contracts in pyproject.toml hold."""

import importlib
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_import_contracts_hold():
    # lint-imports lives beside the interpreter of the venv the tests run in.
    lint = pathlib.Path(sys.executable).with_name("lint-imports")
    done = subprocess.run(
        [str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def _private_names_imported_across_modules():
    import ast

    ours = ("estimator", "planning", "sim")
    found = []
    for package in ours:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module and \
                        node.module.split(".")[0] in ours:
                    found += [f"{path.relative_to(ROOT)}:{node.lineno}: {node.module}.{a.name}"
                              for a in node.names
                              if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_no_private_name_is_imported_across_modules():
    # A leading underscore means "this module's business"; another module that needs the name
    # needs it public, with a docstring.
    assert _private_names_imported_across_modules() == []


def test_the_old_sim_module_paths_are_deprecated_aliases_of_the_new_modules():
    from sim.moved import MOVED

    for old, new in MOVED.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
            alias = importlib.import_module(old)
        assert alias is importlib.import_module(new)
    # Nothing of the package itself imports an old path.
    code = ("import warnings; warnings.simplefilter('error', DeprecationWarning); "
            "import sim, sim.cli, sim.studies.experiments, sim.studies.table1")
    subprocess.run([sys.executable, "-c", code], check=True)
