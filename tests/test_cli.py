import subprocess
import sys

import pytest
from strict_json import strict_loads

from drake_push.cli import main


def test_run_json_plot_and_html(tmp_path, capsys):
    plot, html = tmp_path / "trial.png", tmp_path / "replay.html"
    code = main(["run", "--system", "tactile", "--object", "box", "--friction", "mu1",
                 "--target", "2", "2", "--max-time", "6", "--json", "--plot", str(plot),
                 "--html", str(html)])
    assert code == 0
    summary = strict_loads(capsys.readouterr().out.strip().splitlines()[-1])
    # the skin has no estimate: its figures are null, not NaN
    assert summary["l_rmse"] is None and summary["type_accuracy"] is None
    for key in ("success", "end_reason", "min_distance", "sim_time", "wall_time",
                "real_time_factor"):
        assert key in summary
    assert summary["end_reason"] == "timeout" and summary["sim_time"] == pytest.approx(6.0)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = html.read_text()
    assert "<html" in text.lower() and "meshcat" in text.lower() and len(text) > 10_000


def test_one_line_summary(capsys):
    assert main(["run", "--object", "cylinder", "--friction", "0.3,0.35", "--target", "0",
                 "-2", "--max-time", "3"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("tactile | cylinder | friction [0.3, 0.35] | target [0.0, -2.0]")


@pytest.mark.parametrize("arguments, message", [
    (["--object", "sphere"], "unknown object 'sphere'"),
    (["--target", "nan", "2"], "argument --target: expected a finite number, got 'nan'"),
    (["--friction", "mu7"], "unknown friction set 'mu7'"),
    (["--system", "nope"], "unknown system 'nope'"),
    (["--max-time", "-1"], "expected a positive number"),
    (["--system", "lidar", "--override", "sensors.lidar.backend=optix"],
     "lidar.backend must be one of ('render', 'raycast'), got 'optix'"),
    (["--override", "rps.no_such_field=1"], "rps.no_such_field"),
])
def test_bad_input_gives_one_clear_error(arguments, message):
    process = subprocess.run([sys.executable, "-m", "drake_push.cli", "run", *arguments],
                             capture_output=True, text=True, timeout=120)
    assert process.returncode == 2
    assert message in process.stderr
    assert "Traceback" not in process.stderr


def test_unknown_yaml_key_from_the_cli(tmp_path):
    system = tmp_path / "mine.yaml"
    system.write_text("tactile:\n  taxel_sise: 0.05\n")
    process = subprocess.run([sys.executable, "-m", "drake_push.cli", "run", "--system",
                              str(system)], capture_output=True, text=True, timeout=120)
    assert process.returncode == 2 and "taxel_sise" in process.stderr
    assert "Traceback" not in process.stderr


def test_demo_runs_skin_lidar_cpm_and_delivery_and_writes_replays_plot_and_summary(tmp_path,
                                                                                   capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--max-time", "4"]) == 0
    printed = capsys.readouterr().out
    assert "wrote" in printed
    table = printed[printed.index("run "):].splitlines()
    assert table[2].startswith("skin ") and table[3].startswith("lidar_cpm ")
    assert table[4].startswith("delivery ")
    summary = strict_loads((out / "summary.json").read_text())
    assert set(summary) == {"skin", "lidar_cpm", "delivery"}
    assert summary["skin"]["system"] == "tactile" and summary["lidar_cpm"]["system"] == "lidar"
    assert summary["delivery"]["system"] == "lidar_delivery"
    for run in summary.values():
        assert run["sim_time"] == pytest.approx(4.0)
    # the skin has no estimate; the CPM's is compared with the logged skin
    assert summary["skin"]["l_rmse"] is None
    assert 0.0 <= summary["lidar_cpm"]["presence_accuracy"] <= 1.0
    assert (out / "demo.png").read_bytes()[:4] == b"\x89PNG"
    for label in ("skin", "lidar_cpm", "delivery"):
        assert "meshcat" in (out / f"replay_{label}.html").read_text().lower()


def test_argument_lists():
    from drake_push.arguments import parse_frictions, parse_seeds, parse_targets, split_list
    from drake_push.experiments.paper import NEAR_VAL_TARGETS, NT_TARGETS

    assert parse_targets("2,2;-2,0") == [(2.0, 2.0), (-2.0, 0.0)]
    assert parse_targets("nt;3,0") == [*NT_TARGETS, (3.0, 0.0)]
    assert parse_targets("near-val") == list(NEAR_VAL_TARGETS)
    with pytest.raises(ValueError, match=r"invalid target '2' in --targets '2'"):
        parse_targets("2")
    assert parse_frictions("mu1, 0.3,0.4;mu2") == ["mu1", "0.3,0.4", "mu2"]
    with pytest.raises(ValueError, match="numbers must come in pairs"):
        parse_frictions("mu1,0.3")
    assert parse_seeds("0, 1;2") == [0, 1, 2]
    with pytest.raises(ValueError, match="expected integers"):
        parse_seeds("0,x")
    assert split_list(" box, ;cylinder ") == ["box", "cylinder"]


def test_every_command_registers_and_nothing_imports_torch():
    """The COMMAND_MODULES contract: each module adds parsers with a `func`; building them all
    imports no torch (the CLI starts fast)."""
    code = ("import sys; from drake_push.cli import COMMAND_MODULES, make_parser;"
            "parser = make_parser();"
            "actions = [a for a in parser._actions if a.dest == 'command'][0];"
            "print(all(callable(p.get_default('func')) for p in actions.choices.values()),"
            " 'torch' in sys.modules, len(actions.choices))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out[:2] == ["True", "False"] and int(out[2]) >= 11


def test_bad_number_lists_are_one_line_errors(tmp_path):
    process = subprocess.run([sys.executable, "-m", "drake_push.cli", "robustness", "--out",
                              str(tmp_path), "--noise-cm", "1,x"], capture_output=True,
                             text=True, timeout=120)
    assert process.returncode == 2
    assert "argument --noise-cm: expected comma-separated numbers, got '1,x'" in process.stderr
    assert "Traceback" not in process.stderr
