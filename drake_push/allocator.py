"""The memory allocator of drake-push's processes: tcmalloc where it is installed.

Drake's discrete hydroelastic step allocates and frees many small blocks, and glibc's malloc
and free take about a quarter of the plant's time. With gperftools' tcmalloc (Debian
`libtcmalloc-minimal4`, installed by `make setup`) preloaded, a simulation gives the same
states to the bit, mostly in less time: the tactile loop 0.60-0.96x, the LiDAR loop
0.75-1.05x glibc's over the runs of two days (`benchmarks/bench_allocator.py` and single
pushes; docs/results/README.md, "Speed" and "The command on tcmalloc"). The CPM's
training gives the same networks to the bit under either, in 0.90-1.04x the time
(`bench_allocator.py --workload training`, two runs).

An allocator is chosen when a process starts (LD_PRELOAD), so:
- the `drake-push` command starts itself once more under it before a command that simulates or
  trains (`restart_under_allocator`, called by `drake_push.cli.main`), and what it starts
  inherits it;
- the campaign pool starts its workers with it (`allocator_environment`), whatever the process
  that runs the pool is on.

`DRAKE_PUSH_ALLOCATOR=system` keeps glibc's malloc everywhere; a user's own LD_PRELOAD is left
alone (nothing is preloaded on top of it); off Linux nothing changes.
"""

import os
import sys

ALLOCATOR_VARIABLE = "DRAKE_PUSH_ALLOCATOR"
"""Environment variable choosing the allocator: 'tcmalloc' (the default, where the library is
installed) or 'system' (glibc's malloc)."""
ALLOCATOR_CHOICES = ("tcmalloc", "system")


def preload_library() -> str | None:
    """The library to preload into a process that drake-push starts (LD_PRELOAD), or None for
    the system's malloc: with DRAKE_PUSH_ALLOCATOR=system, where LD_PRELOAD is set already (by
    the user, or by a restart), off Linux, or where tcmalloc is not installed. An unknown
    DRAKE_PUSH_ALLOCATOR is a ValueError naming the choices."""
    raw = os.environ.get(ALLOCATOR_VARIABLE, "")
    choice = raw.strip().lower() or "tcmalloc"
    if choice not in ALLOCATOR_CHOICES:
        raise ValueError(f"{ALLOCATOR_VARIABLE} must be one of {ALLOCATOR_CHOICES}, got {raw!r}")
    if choice == "system" or os.environ.get("LD_PRELOAD") or not sys.platform.startswith("linux"):
        return None
    import ctypes.util

    return ctypes.util.find_library("tcmalloc_minimal")


def allocator_environment() -> dict:
    """The environment additions that start a child process on `preload_library()`: its
    LD_PRELOAD, or nothing."""
    library = preload_library()
    return {} if library is None else {"LD_PRELOAD": library}


def restart_under_allocator() -> None:
    """Replaces this process by the same command line (`sys.orig_argv`) under
    `preload_library()`, where there is one; returns without doing anything otherwise, and if
    the restart itself fails. The restarted process has LD_PRELOAD set, so it does not restart
    again. Only for a process started as a command: it runs the whole command line again."""
    additions = allocator_environment()
    if not additions:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execve(sys.executable, sys.orig_argv, {**os.environ, **additions})
    except OSError:
        return
