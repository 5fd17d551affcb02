"""The documentation site builds with ``mkdocs build --strict`` (as .ci/run does).

Here so that every change that breaks a link, an anchor or a docstring of the API reference fails
the test suite that each change runs before landing, not only CI.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(
    shutil.which("mkdocs") is None and not os.environ.get("CI"),
    reason="needs the docs extra (pip install -e '.[docs]'); never skipped in CI",
)
def test_the_docs_build_strictly(tmp_path: Path) -> None:
    env = os.environ | {"NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    warnings = [line for line in done.stderr.splitlines() if "WARNING" in line]
    assert done.returncode == 0, "\n".join(warnings) or done.stderr[-2000:]
    assert (tmp_path / "api" / "index.html").is_file()
    assert "CMFBOSampler" in (tmp_path / "api" / "index.html").read_text()
