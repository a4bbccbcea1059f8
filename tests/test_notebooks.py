"""Execute every notebook (jupytext py:percent scripts) in quick mode so none rots."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.py"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path):
    env = dict(os.environ, JAXFLIGHT_QUICK="1", JAXFLIGHT_FIGDIR=str(tmp_path), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(path)], env=env, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert list(tmp_path.glob("*.png")), "the notebook saved no figure"


def test_notebooks_are_jupytext_percent():
    for path in NOTEBOOKS:
        head = path.read_text().splitlines()[:12]
        assert any("format_name: percent" in line for line in head), path
