"""The lint step as a test, as ROS 2 packages carry it (ament_flake8 / ament_pep257): ruff with
the rules in ruff.toml over the whole source tree. Skipped where ruff is not installed.
"""
import importlib.util
import shutil
import subprocess
import sys

import pytest

from aeroservo_sim.testing import SOURCE_ROOT

pytestmark = [pytest.mark.lint, pytest.mark.process]


def _ruff():
    # the ruff of this interpreter's environment first: `make test` runs the venv's python
    # without the venv on PATH, where a PATH lookup found none and the test always skipped
    if importlib.util.find_spec('ruff') is not None:
        return [sys.executable, '-m', 'ruff']
    found = shutil.which('ruff')
    return [found] if found else None


def test_ruff():
    ruff = _ruff()
    if ruff is None:
        pytest.skip('ruff is not installed (pip install ruff)')
    p = subprocess.run([*ruff, 'check', '--no-cache', '.'], cwd=SOURCE_ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
