"""Import the plugin from its source folder, so the unit tests run before it is installed; the
``installed`` fixture installs it for the tests that need it the way a third party would."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE / "src"))


@pytest.fixture(scope="session")
def installed(tmp_path_factory):
    """pip-install a copy of the package (keeping build files out of the source tree); removed afterwards."""
    copy = tmp_path_factory.mktemp("dist") / "workbench-plugin-template"
    shutil.copytree(HERE, copy, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__", "tests"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["install", "--no-deps", str(copy)], check=True)
    try:
        yield
    finally:
        subprocess.run(pip + ["uninstall", "-y", "workbench-plugin-template"], check=False)
