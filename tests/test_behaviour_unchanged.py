"""The restructure of the code (issue "Layout a newcomer can change one stage in") must not
change behaviour: six `drake-push run --json` summaries recorded before anything moved
(tests/data/behaviour_summaries.json: tactile, lidar and rgbd, box and cylinder, μ1, target
(1.0, 0.3), 45 s) must come out identical, but for the wall-clock figures: every text, count
and flag to the letter, every float to 1e-4 relative (or 1e-9 absolute). On the machine that
recorded them they come out to the bit; on another CPU (the session of 2026-12-21 had an AMD
EPYC with AVX-512; the recording machine's CPU is not known) they differ: the tactile runs by up
to 3e-14 relative, the CPM-driven ones by up to 4.5e-6 (the float32 networks; e.g. a LiDAR
l_rmse of 0.00331817 against 0.00331818 m), with the same end reasons. A change of behaviour
moves them by far more.

The six cover every end reason a short push can have: the skin reaching the target (success),
a CPM stopping on its estimate (stopped) and the time limit (timeout).

Every field the recording holds is compared; fields added to `TrialSummary` since (e.g.
`l_rmse_centre`, the l̂ error against the skin's force-weighted contact centre) are new figures,
not changed behaviour, so they are allowed, but they must be present, and the recorded ones must
still be there with the same values."""

import contextlib
import io
import json
import math
from pathlib import Path

import pytest

from drake_push.cli import main

RECORDED = json.loads((Path(__file__).parent / "data" / "behaviour_summaries.json").read_text())
WALL_CLOCK = ("wall_time", "real_time_factor")


NEW_FIELDS = ("l_rmse_centre",)
"""Summary fields added after the recording: present in every summary, not in the recording."""


def _normalised(summary: dict, keys) -> dict:
    """The summary's `keys` without wall-clock figures, NaN written as None (JSON null); a key
    it lacks reads as the string "<missing>" (so a dropped field fails the comparison)."""
    return {key: (None if isinstance(value, float) and math.isnan(value) else value)
            for key, value in ((k, summary.get(k, "<missing>")) for k in keys)
            if key not in WALL_CLOCK}


def _to_float_tolerance(recorded: dict) -> dict:
    """The recording with each float as pytest.approx(value, rel=1e-4, abs=1e-9) (see the
    module's docstring); other values compare exactly."""
    return {key: (pytest.approx(value, rel=1e-4, abs=1e-9) if isinstance(value, float) else value)
            for key, value in recorded.items()}


def test_the_recording_holds_no_new_field():
    """The new fields are checked for presence only: the recording predates them."""
    assert all(not set(NEW_FIELDS) & set(s) for s in RECORDED.values())


def test_the_recording_covers_every_short_push_ending():
    assert {s["end_reason"] for s in RECORDED.values()} == {"success", "stopped", "timeout"}


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_run_json_summary_is_unchanged(name):
    system, object_name = name.split("-")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["run", "--system", system, "--object", object_name, "--friction", "mu1",
                     "--target", "1.0", "0.3", "--max-time", "45", "--json"])
    assert code == 0
    summary = json.loads(out.getvalue().strip().splitlines()[-1])
    assert _normalised(summary, RECORDED[name]) == _to_float_tolerance(RECORDED[name])
    assert set(summary) - set(RECORDED[name]) - set(WALL_CLOCK) == set(NEW_FIELDS)
    if system == "tactile":
        assert summary["l_rmse_centre"] is None  # no estimate where the skin drives
    else:  # a CPM drove: its l̂ is compared with the centre of the touched region (m)
        assert 0.0 <= summary["l_rmse_centre"] < 0.5
