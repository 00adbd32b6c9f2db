"""The tutorials are executed, in their short mode, as the user would run them."""

import os
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
TUTORIALS = sorted(DOCS.glob("tutorial_*.py"))


def test_there_are_tutorials():
    assert any(p.name == "tutorial_tactile.py" for p in TUTORIALS)


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_runs_and_writes_its_figure(path, tmp_path):
    notebook = jupytext.read(path)
    assert sum(cell.cell_type == "markdown" for cell in notebook.cells) >= 2
    env = dict(os.environ, DRAKE_PUSH_TUTORIAL_SHORT="1", DRAKE_PUSH_TUTORIAL_OUT=str(tmp_path),
               MPLBACKEND="Agg")
    process = subprocess.run([sys.executable, str(path)], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=300)
    assert process.returncode == 0, process.stderr[-2000:]
    figures = list(tmp_path.glob("*.png"))
    assert figures and all(f.read_bytes()[:4] == b"\x89PNG" for f in figures)


def test_tactile_tutorial_pushes_the_cylinder(tmp_path):
    env = dict(os.environ, DRAKE_PUSH_TUTORIAL_SHORT="1", DRAKE_PUSH_TUTORIAL_OUT=str(tmp_path))
    out = subprocess.run([sys.executable, str(DOCS / "tutorial_tactile.py")], env=env,
                         capture_output=True, text=True, timeout=300).stdout
    # In 20 s the base reaches the cylinder (1 s of approach at 0.01 m/s) and keeps contact.
    fraction = float(out.split("contact in ")[1].split("%")[0])
    assert fraction >= 80
