"""drake_push.allocator: the `drake-push` command restarts itself on tcmalloc (Debian
libtcmalloc-minimal4, installed by make setup) unless told otherwise. (The campaign pool's
workers: tests/test_campaign.py.)"""

import os
import subprocess
import sys
import textwrap

import pytest

from drake_push import allocator, cli
from drake_push.allocator import ALLOCATOR_VARIABLE, preload_library, restart_under_allocator


@pytest.fixture
def execve_calls(monkeypatch):
    """os.execve recorded instead of run; the environment as a fresh shell would have it."""
    calls = []
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv(ALLOCATOR_VARIABLE, raising=False)
    monkeypatch.setattr(sys, "orig_argv", ["python", "/venv/bin/drake-push", "run", "--json"])
    monkeypatch.setattr(allocator.os, "execve", lambda *call: calls.append(call))
    return calls


def test_the_restart_runs_the_same_command_line_with_tcmalloc_preloaded(execve_calls):
    library = preload_library()
    assert library is not None and "tcmalloc" in library, "run make setup"
    restart_under_allocator()
    [(path, argv, env)] = execve_calls
    assert path == sys.executable
    assert argv == ["python", "/venv/bin/drake-push", "run", "--json"]
    assert env["LD_PRELOAD"] == library
    assert {k: v for k, v in env.items() if k != "LD_PRELOAD"} == dict(os.environ)


@pytest.mark.parametrize("variable, value", [(ALLOCATOR_VARIABLE, "system"),
                                             (ALLOCATOR_VARIABLE, " System "),
                                             ("LD_PRELOAD", "libjemalloc.so.2")])
def test_no_restart_with_the_system_allocator_or_a_users_preload(execve_calls, monkeypatch,
                                                                  variable, value):
    assert preload_library() is not None  # without the setting it would restart
    monkeypatch.setenv(variable, value)
    restart_under_allocator()
    assert execve_calls == []


def test_a_failed_restart_carries_on_in_this_process(monkeypatch):
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv(ALLOCATOR_VARIABLE, raising=False)

    tried = []

    def fail(*call):
        tried.append(call)
        raise PermissionError("exec refused")

    monkeypatch.setattr(allocator.os, "execve", fail)
    assert restart_under_allocator() is None  # no exception
    assert len(tried) == 1  # the restart was tried, and refused


def test_a_bad_choice_is_an_error_naming_the_variable_and_the_choices(monkeypatch):
    monkeypatch.setenv(ALLOCATOR_VARIABLE, "jemalloc")
    with pytest.raises(ValueError, match=r"DRAKE_PUSH_ALLOCATOR must be one of \('tcmalloc', "
                                         r"'system'\), got 'jemalloc'"):
        preload_library()


def test_main_called_with_arguments_never_restarts(execve_calls, capsys):
    """A test or a user's script calling main(argv) keeps its process."""
    assert not cli.started_as_command()  # pytest is not drake-push
    assert cli.main(["systems"]) == 0
    assert execve_calls == []
    assert "lidar:" in capsys.readouterr().out


def test_the_quick_commands_are_commands():
    """A command renamed without QUICK_COMMANDS following would restart for nothing."""
    commands = cli.make_parser()._subparsers._group_actions[0].choices
    assert set(cli.QUICK_COMMANDS) <= set(commands)
    assert {"run", "demo", "train", "reproduce", "evaluate", "collect"} <= \
        set(commands) - set(cli.QUICK_COMMANDS)


_COMMAND = textwrap.dedent("""
    import sys
    import drake_push.cli.run as run_command
    from drake_push import cli

    def report(args):  # stands in for the trial: which allocator is this process on?
        print("tcmalloc" in open("/proc/self/maps").read(), flush=True)
        return 0

    run_command._cmd_run = report
    sys.argv[0] = "drake-push"  # as the console script sees itself
    sys.exit(cli.main())
""")


@pytest.mark.parametrize("choice, on_tcmalloc", [(None, "True"), ("system", "False")])
def test_the_command_restarts_once_on_tcmalloc(tmp_path, choice, on_tcmalloc):
    script = tmp_path / "command.py"
    script.write_text(_COMMAND)
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", ALLOCATOR_VARIABLE)}
    if choice is not None:
        env[ALLOCATOR_VARIABLE] = choice
    done = subprocess.run([sys.executable, str(script), "run"], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [on_tcmalloc]  # printed once: the restart did not loop
