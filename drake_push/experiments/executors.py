"""Executors: where a campaign's trials run, and running one spec.

`run_spec` builds and runs one trial from its TrialSpec; `run_spec_safely` turns any exception
into an "error" result. Executors run specs in this process (`SerialExecutor`), in a local
process pool (`ProcessExecutor`, one worker per core, each building its own Diagram: Drake
diagrams do not pickle) or on Ray (`RayExecutor`). Every executor calls `on_result(spec,
result)` in the calling process as each trial finishes; a trial that raises is returned as an
"error" result, never raised.
"""

import contextlib
import dataclasses
import math
import os
import random
import threading
import time
import traceback
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_push.allocator import allocator_environment
from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.summary import TrialResult, TrialSummary
from drake_push.experiments.trial import configure, run_trial
from drake_push.sim.world import friction_pair
from drake_push.station.config import load_system_config
from drake_push.station.overrides import apply_overrides


def seed_from_key(spec: TrialSpec) -> int:
    """The 32-bit seed of numpy/random for `spec` (from its key, which includes spec.seed)."""
    return int(spec.key, 16) % (2 ** 32)


def seeded_sensors(config, seed: int):
    """`config` with `seed` added to the seeds of its LiDAR's and RGB-D camera's noise, so that
    trials that differ only in TrialSpec.seed see different noise (seed 0 keeps the config's)."""
    if seed == 0:
        return config
    sensors = config.sensors
    return dataclasses.replace(config, sensors=dataclasses.replace(
        sensors, lidar=dataclasses.replace(sensors.lidar, seed=sensors.lidar.seed + seed),
        rgbd=dataclasses.replace(sensors.rgbd, seed=sensors.rgbd.seed + seed)))


def run_spec(spec: TrialSpec):
    """Loads the spec's system, applies object, friction and overrides, offsets the sensor noise
    seeds by spec.seed (`seeded_sensors`), seeds numpy and random from the spec key and runs the
    trial. Raises on bad specs (unknown system, object, ...)."""
    config = configure(load_system_config(spec.system), spec.object, spec.friction)
    config = seeded_sensors(apply_overrides(config, spec.overrides), spec.seed)
    config.validate()
    seed = seed_from_key(spec)
    np.random.seed(seed)
    random.seed(seed)
    return run_trial(config, spec.target, system_name=Path(spec.system).stem)


def error_result(spec: TrialSpec, error: str, wall_time: float = 0.0):
    """The TrialResult recorded for a trial that could not run: end_reason "error", no series."""
    try:
        pair = friction_pair(spec.friction)
        friction = [pair.object_ground, pair.object_robot]
    except ValueError:
        friction = [math.nan, math.nan]
    nan = math.nan
    summary = TrialSummary(
        system=Path(spec.system).stem, object=spec.object, friction=friction,
        target=list(spec.target), success=False, end_reason="error", min_distance=nan,
        min_distance_time=nan, mean_abs_l=nan, swept_angle_norm=nan, sim_time=0.0,
        wall_time=wall_time, real_time_factor=0.0, error=error)
    return TrialResult(summary=summary, series={})


def run_spec_safely(spec: TrialSpec):
    """`run_spec`, but any exception becomes an error result ("Type: message")."""
    start = time.perf_counter()
    try:
        return run_spec(spec)
    except Exception as exception:  # a campaign records every failure and goes on
        message = " ".join(str(exception).split()) or repr(exception)
        return error_result(spec, f"{type(exception).__name__}: {message}"[:2000],
                            time.perf_counter() - start)


# ---------------------------------------------------------------- executors

class SerialExecutor:
    """Runs the specs one after the other in this process."""

    name = "serial"

    def __init__(self, function=run_spec_safely):
        self.function = function

    def run(self, specs, on_result) -> None:
        for spec in specs:
            on_result(spec, self.function(spec))


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells, else all)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent_pid:  # the parent died (even by SIGKILL): stop at once
            os._exit(1)


def _worker_main(conn, parent_pid: int, function) -> None:
    """A pool worker: receives specs, sends back results, until None or the pipe closes."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    try:
        conn.send(_READY)  # the spawn bootstrap (which imports the parent's script) is over
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            spec = conn.recv()
        except (EOFError, OSError):
            return
        if spec is None:
            return
        result = function(spec)
        try:
            conn.send(result)
        except (BrokenPipeError, OSError):
            return
        except Exception:  # an unpicklable result: report it as the trial's error
            conn.send(error_result(spec, "cannot send the result to the campaign: "
                                         + traceback.format_exc(limit=1).strip()))


_READY = "drake-push-worker-ready"
"""What a worker sends once it has started, before any trial's result."""

WORKERS_DO_NOT_START = (
    "the campaign's worker processes die as they start (exit code {code}), before running any "
    "trial. A spawned worker first imports the script that started the campaign: a script that "
    "runs its campaign at import starts it again inside every worker (put that code under "
    "`if __name__ == \"__main__\":`), and a script read from standard input cannot be imported "
    "at all (save it to a file). Or use the serial executor. The workers' own error is on "
    "standard error above.")


class WorkerStartError(RuntimeError):
    """The pool's workers die before they are ready to run a trial (not a trial's fault)."""


_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
@contextlib.contextmanager
def _worker_environment():
    """What spawned workers inherit: one BLAS/OpenMP thread each (unless the user set otherwise:
    a pool already fills the cores, and idle BLAS threads spinning beside the other workers
    cost ~15 % of each trial's time on 2 cores) and tcmalloc preloaded
    (`drake_push.allocator.allocator_environment`)."""
    added = {name: "1" for name in _THREAD_VARIABLES if name not in os.environ}
    added.update(allocator_environment())
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


@dataclass
class _Worker:
    process: object
    conn: object
    spec: TrialSpec | None = None


class ProcessExecutor:
    """A local pool of `workers` processes (default: one per core), started with "spawn"; each
    builds its own Diagram. A worker that dies (killed, crashed) is replaced and its trial
    retried; a trial in flight in `max_crashes` worker deaths is recorded as an error. Workers
    that die before they are ready, `max_crashes` per worker while none has ever been ready
    (the script that started the pool runs it again at import), raise `WorkerStartError`."""

    name = "process"

    def __init__(self, workers: int | None = None, max_crashes: int = 2,
                 function=run_spec_safely):
        workers = available_cores() if workers is None else workers
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers
        self.max_crashes = max_crashes
        self.function = function
        self._pool: list[_Worker] = []

    def worker_pids(self) -> list[int]:
        """Process ids of the live workers (for monitoring and tests)."""
        return [w.process.pid for w in self._pool if w.process.is_alive()]

    def _start_worker(self, context) -> _Worker:
        parent_conn, child_conn = context.Pipe()
        process = context.Process(target=_worker_main,
                                  args=(child_conn, os.getpid(), self.function),
                                  daemon=True, name="drake-push-worker")
        with _worker_environment():
            process.start()
        child_conn.close()
        return _Worker(process=process, conn=parent_conn)

    def run(self, specs, on_result) -> None:
        import multiprocessing
        from multiprocessing.connection import wait

        pending = deque(specs)
        if not pending:
            return
        context = multiprocessing.get_context("spawn")
        crashes = Counter()
        self._ever_ready, self._start_deaths = False, 0
        self._pool = [self._start_worker(context)
                      for _ in range(min(self.workers, len(pending)))]
        try:
            while pending or any(w.spec is not None for w in self._pool):
                for index, worker in enumerate(self._pool):
                    if worker.spec is None and pending:
                        if not worker.process.is_alive():  # died idle: no trial lost
                            worker.conn.close()
                            worker = self._pool[index] = self._start_worker(context)
                        worker.spec = pending.popleft()
                        try:
                            worker.conn.send(worker.spec)
                        except (BrokenPipeError, OSError):
                            pass  # it just died: its sentinel reports it below
                busy = [w for w in self._pool if w.spec is not None]
                wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
                for worker in busy:
                    result = None
                    try:
                        if worker.conn.poll():
                            result = worker.conn.recv()
                    except (EOFError, OSError):
                        pass
                    if isinstance(result, str) and result == _READY:
                        self._ever_ready = True
                    elif result is not None:
                        spec, worker.spec = worker.spec, None
                        on_result(spec, result)
                    elif not worker.process.is_alive():
                        self._replace_dead(worker, context, crashes, pending, on_result)
        finally:
            self._stop()

    def _replace_dead(self, worker, context, crashes, pending, on_result) -> None:
        spec, worker.spec = worker.spec, None
        code = worker.process.exitcode
        if not self._ever_ready:  # no worker has started yet: not the trial's fault
            self._start_deaths += 1
            if self._start_deaths >= self.max_crashes * self.workers:
                raise WorkerStartError(WORKERS_DO_NOT_START.format(code=code))
            pending.appendleft(spec)
        else:
            crashes[spec] += 1
            if crashes[spec] >= self.max_crashes:
                on_result(spec, error_result(
                    spec, f"WorkerDied: the worker process died (exit code {code}) while "
                          f"running this trial, {crashes[spec]} times"))
            else:
                pending.appendleft(spec)
        worker.conn.close()
        index = self._pool.index(worker)
        self._pool[index] = self._start_worker(context)

    def _stop(self) -> None:
        for worker in self._pool:
            try:
                worker.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + 5.0
        for worker in self._pool:
            if worker.spec is not None:  # interrupted mid-trial: do not wait for it
                worker.process.terminate()
            worker.process.join(max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
        self._pool = []


class RayExecutor:
    """Runs the specs as Ray tasks (1 CPU each). Uses the running Ray instance if `ray.init` was
    already called, else `ray.init(address)` (None: RAY_ADDRESS, a running cluster or a new local
    instance) and shuts it down at the end. Every node needs drake-push installed. At most
    `max_in_flight` tasks are submitted at once (default: twice the cluster's CPUs)."""

    name = "ray"

    def __init__(self, address: str | None = None, max_in_flight: int | None = None,
                 function=run_spec_safely):
        self.address = address
        self.max_in_flight = max_in_flight
        self.function = function

    def run(self, specs, on_result) -> None:
        try:
            import ray
        except ImportError:
            raise ValueError("the ray executor needs Ray: pip install 'drake-push[ray]'") from None
        pending = deque(specs)
        if not pending:
            return
        started = not ray.is_initialized()
        if started:
            try:
                ray.init(address=self.address, include_dashboard=False)
            except ConnectionError as error:
                raise ValueError(f"cannot connect to Ray at {self.address!r}: {error}") from None
        try:
            task = ray.remote(num_cpus=1, max_retries=2)(self.function)
            window = self.max_in_flight or max(
                1, 2 * int(ray.cluster_resources().get("CPU", 1)))
            in_flight = {}
            while pending or in_flight:
                while pending and len(in_flight) < window:
                    spec = pending.popleft()
                    in_flight[task.remote(spec)] = spec
                done, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in done:
                    spec = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as error:  # the task's worker or node died
                        message = " ".join(str(error).split())[:2000]
                        result = error_result(spec, f"{type(error).__name__}: {message}")
                    on_result(spec, result)
        finally:
            if started:
                ray.shutdown()


EXECUTORS = ("process", "serial", "ray")


def make_executor(name: str = "process", workers: int | None = None,
                  address: str | None = None):
    """An executor by name (EXECUTORS); `workers` sizes the process pool (or Ray's in-flight
    window), `address` is the Ray cluster's."""
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}: expected one of {', '.join(EXECUTORS)}")
    if address is not None and name != "ray":
        raise ValueError(f"--address is for the ray executor, not {name!r}")
    if name == "serial":
        return SerialExecutor()
    if name == "process":
        return ProcessExecutor(workers)
    return RayExecutor(address, max_in_flight=workers)
