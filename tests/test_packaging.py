"""A non-editable install (``pip install .``) maps the built-in robots from any directory.

The package is built from a copy of the source tree and installed with ``--no-deps`` into a fresh
venv (``--system-site-packages``) that sees the test environment's packages, so that nothing is
downloaded. The test checks that ``pipeline`` then comes from that venv, not from the source tree.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig

import pytest

from tests.helpers import ROOT, tracked_robot_names

#: Subprocesses, kills and clusters: the slow tier (`make test-fast` leaves it out).
pytestmark = pytest.mark.slow

#: The installed interpreter's environment: no PYTHONPATH, which would import a checkout instead.
CLEAN_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pkg")
    src = tmp / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "outputs", "build", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis"
        ),
    )
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    # The test environment's own site-packages (with its .pth files: Pinocchio's cmeel prefix), after the venv's.
    parent = sysconfig.get_paths()["purelib"]
    (tmp / "venv" / site.split(str(venv) + "/", 1)[1] / "_test_env.pth").write_text(
        f"import site; site.addsitedir({parent!r})\n"
    )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            str(src),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return py


def test_installed_package_maps_puma560_from_another_directory(installed, tmp_path):
    where = subprocess.run(
        [str(installed), "-c", "import pipeline; print(pipeline.__file__)"],
        cwd=tmp_path,
        env=CLEAN_ENV,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "site-packages" in where and str(ROOT) not in where
    res = subprocess.run(
        [
            str(installed),
            "-m",
            "pipeline",
            "map",
            "puma560",
            "--scheduler",
            "sync",
            "--actuators",
            "original",
            "--quiet",
        ],
        cwd=tmp_path,
        env=CLEAN_ENV,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    man = json.loads((tmp_path / "outputs" / "puma560" / "manifest.json").read_text())
    assert man["status"] == "complete" and man["rows"]["capability"] == 480
    assert "site-packages" in man["config"]
    res = subprocess.run(
        [str(installed), "-m", "pipeline", "verify", "puma560"],
        cwd=tmp_path,
        env=CLEAN_ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stdout + res.stderr


def test_installed_package_lists_every_builtin_robot(installed, tmp_path):
    code = "from pipeline.model import robot_names; print(' '.join(robot_names()))"
    names = subprocess.run(
        [str(installed), "-c", code], cwd=tmp_path, env=CLEAN_ENV, capture_output=True, text=True, check=True
    ).stdout.split()
    assert names == tracked_robot_names()


def test_installed_package_ships_the_example_trajectories(installed, tmp_path):
    code = (
        "from pipeline.model.robot import data_dir; d = data_dir('configs') / 'trajectories'; "
        "print(d, sorted(p.name for p in d.glob('*.csv')))"
    )
    out = subprocess.run(
        [str(installed), "-c", code], cwd=tmp_path, env=CLEAN_ENV, capture_output=True, text=True, check=True
    ).stdout
    assert "site-packages" in out and "['panda_reach.csv', 'puma560_pick.csv']" in out


def test_every_code_package_is_listed_for_setuptools():
    """pyproject's explicit ``packages`` list names every folder of pipeline/ that has an
    ``__init__.py`` (a new subpackage left out installs without its modules: ModuleNotFoundError
    only outside the source tree)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "pipeline").rglob("__init__.py")
        if "_data" not in p.parts
    }
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"
