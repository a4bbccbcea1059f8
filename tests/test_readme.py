"""The README's Python examples run as written (so the API tour cannot rot)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).parent.parent / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_python_examples():
    assert len(_blocks()) >= 3


@pytest.mark.slow
def test_readme_examples_run(tmp_path):
    # Run in a scratch folder (outputs such as mc.nc land there), with the repo's paths.
    root = str(README.parent) + "/"
    code = "\n".join(_blocks()).replace('"jaxflight/cases/', '"' + root + "jaxflight/cases/")
    script = tmp_path / "readme_examples.py"
    script.write_text(code)
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
        env={**__import__("os").environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
