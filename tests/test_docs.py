"""The tutorials are executed, in their short mode, as the user would run them: each once, in a
scratch folder, and what each prints and writes is checked."""

import os
import subprocess
import sys
from pathlib import Path

import jupytext
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
TUTORIALS = sorted(DOCS.glob("tutorial_*.py"))


@pytest.fixture(scope="module")
def tutorial_runs(tmp_path_factory):
    """tutorial stem -> (its stdout, the folder it wrote to), each tutorial run once on demand."""
    runs = {}

    def run(stem: str):
        if stem not in runs:
            out = tmp_path_factory.mktemp(stem)
            env = dict(os.environ, DRAKE_PUSH_TUTORIAL_SHORT="1",
                       DRAKE_PUSH_TUTORIAL_OUT=str(out), MPLBACKEND="Agg")
            process = subprocess.run([sys.executable, str(DOCS / f"{stem}.py")], env=env,
                                     cwd=out, capture_output=True, text=True, timeout=300)
            assert process.returncode == 0, process.stderr[-2000:]
            runs[stem] = (process.stdout, out)
        return runs[stem]

    return run


def test_there_are_tutorials():
    assert {"tutorial_tactile", "tutorial_analysis", "tutorial_real_data"} <= \
        {p.stem for p in TUTORIALS}


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.stem)
def test_tutorial_runs_and_writes_its_figure(path, tutorial_runs):
    notebook = jupytext.read(path)
    assert sum(cell.cell_type == "markdown" for cell in notebook.cells) >= 2
    _, out = tutorial_runs(path.stem)
    figures = list(out.glob("*.png"))
    assert figures and all(f.read_bytes()[:4] == b"\x89PNG" for f in figures)


def test_tactile_tutorial_pushes_the_cylinder(tutorial_runs):
    stdout, _ = tutorial_runs("tutorial_tactile")
    # In 20 s the base reaches the cylinder (1 s of approach at 0.01 m/s) and keeps contact.
    fraction = float(stdout.split("contact in ")[1].split("%")[0])
    assert fraction >= 80


def test_real_data_tutorial_reads_the_fixture_back_as_the_loop_saw_it(tutorial_runs):
    stdout, out = tutorial_runs("tutorial_real_data")
    # 0.0 on the machine that recorded the fixture; float32 rounding of the LSTMs on another
    # CPU (1.7e-8 m on the AVX-512 machine of 2026-12-21)
    line = stdout.split("type equal in every frame: ")[1].splitlines()[0]
    assert line.startswith("True | max |l - l_in_loop| = "), line
    assert float(line.split("= ")[1].removesuffix(" m")) < 1e-6, line
    assert "same estimates as above: True" in stdout
    assert (out / "tutorial_real_data.png").read_bytes()[:4] == b"\x89PNG"
