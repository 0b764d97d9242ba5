"""Running a grid's trials: one trial (:func:`run_trial`, the unit that a
worker runs), a local process pool (the default) and Ray, all driven by
:func:`run_grid`, which commits each finished trial to the database in the
driver process.

Workers limit BLAS/OpenMP to one thread each and keep the pick diagrams they
build (one per scenario, object and method), reusing them across trials
with a fresh context per trial (the outcome is the same as with a new
diagram; it saves the ~0.15 s build).

A pool worker that dies (killed, or a crash in native code) breaks the pool:
the driver starts a new one and re-runs the trials that were in flight (up
to three times, then the trial is stored with outcome ``error``).  Ray
retries such tasks itself.  Pool workers exit when the driver dies.

With Ray, the trials run as tasks on any node of the cluster and their rows
come back to the driver, which alone writes the database; each row names the
Ray node it ran on (``node``).  ``--ray auto`` starts a local one-node Ray on
127.0.0.1 for this run; ``--ray ADDRESS`` joins an existing cluster (its nodes
are the cluster's and outlive the run; the run's worker processes do not).
"""

from __future__ import annotations

import collections
import dataclasses
import ipaddress
import itertools
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from egrasp_drake.apps.bench.grid import Grid, GridError, Trial
from egrasp_drake.apps.bench.progress import Progress
from egrasp_drake.apps.bench.store import DatabaseError, ResultStore, code_version

__all__ = [
    "TrialSettings",
    "run_trial",
    "run_trial_on_ray",
    "run_grid",
    "RunSummary",
    "THREAD_VARS",
]

THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "BLIS_NUM_THREADS",
)
MAX_ATTEMPTS = 3


@dataclass(frozen=True)
class TrialSettings:
    """What every trial of a grid shares (picklable, small)."""

    scenario: str
    success_height: float
    lift_height: float
    lift_peak_acceleration: float
    hold_time: float
    distractors_follow_bin: bool
    code_version: str
    observe: str = "look_at"  # rows stored before this field existed were "fixed"
    free_space: str = (
        "simulated"  # run_pick's free_space (rows stored before this field: "simulated")
    )
    physics: str = "reference"  # run_pick's physics (rows stored before this field: "reference")
    clearing: dict | None = None  # a clearing grid's (grid.ClearingSettings as a dict)
    vgn: dict | None = None  # a clutter-removal grid's (grid.VgnSettings as a dict)

    @classmethod
    def from_grid(cls, grid: Grid, version: str | None = None) -> TrialSettings:
        return cls(
            grid.scenario,
            grid.success_height,
            grid.lift_height,
            grid.lift_peak_acceleration,
            grid.hold_time,
            grid.distractors_follow_bin,
            version or code_version(),
            grid.observe,
            grid.free_space,
            grid.physics,
            None if grid.clearing is None else dataclasses.asdict(grid.clearing),
            None if grid.vgn is None else dataclasses.asdict(grid.vgn),
        )


# ---------------------------------------------------------------------------
# one trial (runs in a worker)

_SCENARIOS: dict = {}
_PICK_CACHE: collections.OrderedDict = collections.OrderedDict()
_PICK_CACHE_SIZE = 4


class _BoundedCache(dict):
    """run_pick's diagram cache, keeping the most recently added few."""

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        while len(self) > _PICK_CACHE_SIZE:
            del self[next(iter(self))]


_DIAGRAMS = _BoundedCache()


def trial_scenario(settings: TrialSettings, trial: Trial):
    """The scenario of a trial: the grid's, with the target model replaced by
    the trial's object (not in a clearing grid, whose trial's object is its
    experiment) and its random placement restricted to the distance bin
    (and the other randomly placed objects' too, with ``distractors_follow_bin``)."""
    from egrasp_drake.apps.pick import scenario_with_object
    from egrasp_drake.systems.scenario import load_scenario

    base = _SCENARIOS.get(settings.scenario)
    if base is None:
        base = _SCENARIOS[settings.scenario] = load_scenario(settings.scenario)
    if settings.vgn:  # (the objects are the round's pool, placed by apps.vgn_clutter)
        return base
    sc = scenario_with_object(base, None if settings.clearing else trial.object)
    objs = []
    for i, o in enumerate(sc.objects):
        if o.placement is not None and (i == 0 or settings.distractors_follow_bin):
            o = dataclasses.replace(
                o,
                placement=dataclasses.replace(
                    o.placement, min_distance=trial.bin.min, max_distance=trial.bin.max
                ),
            )
        elif i == 0:
            raise GridError(
                f"{sc.source}: the first object (the target) needs a random 'placement' "
                "for a benchmark grid"
            )
        objs.append(o)
    return dataclasses.replace(sc, objects=objs)


def pick_params(settings: TrialSettings):
    from egrasp_drake.systems.pick import PickParams
    from egrasp_drake.systems.validation import GraspValidatorParams

    return (
        PickParams(
            lift_height=settings.lift_height,
            lift_peak_acceleration=settings.lift_peak_acceleration,
            hold_time=settings.hold_time,
        ),
        GraspValidatorParams(lift_height=settings.lift_height),
    )


def trial_pick(trial: Trial, settings: TrialSettings):
    """``run_pick``'s ``(TrialSetup, PickOptions)`` for a trial of a grid with ``settings``."""
    from egrasp_drake.apps.pick import PickOptions, TrialSetup

    pp, vp = pick_params(settings)
    vgn = {}
    if settings.vgn:  # (one observation, the protocol's pregrasp, retreat and depth noise)
        pp = dataclasses.replace(pp, second_look=False)
        # (the pregrasp where planned: the protocol fails a contact there)
        vp = dataclasses.replace(
            vp,
            pregrasp_distance=settings.vgn["pregrasp_distance"],
            pregrasp_tolerance=vp.position_tolerance,
            retreat="vgn",
        )
        vgn = dict(
            depth_noise=settings.vgn["depth_noise"],
            # (a grid stored before the key, replayed, has none: Grid.spec drops it when off)
            depth_tare=settings.vgn.get("depth_tare", False),
            pregrasp_check=True,
        )
    return TrialSetup(trial.noise, trial.noise_seed, trial.placement_seed), PickOptions(
        method=trial.method,
        pick_params=pp,
        validator_params=vp,
        success_height=settings.success_height,
        look_at=settings.observe == "look_at",
        free_space=settings.free_space,
        physics=settings.physics,
        **vgn,
    )


def clearing_scenario(settings: TrialSettings, trial: Trial, placed):
    """A clearing trial's scenario: ``placed`` (:func:`trial_scenario`'s, where the
    objects are placed) with the arm base of the trial's experiment."""
    import math

    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform, RollPitchYaw

    (e,) = [x for x in settings.clearing["experiments"] if x["name"] == trial.object]
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, math.radians(e["base_yaw_deg"])), e["base_xyz"])
    arm = dataclasses.replace(placed.arm, base_pose=Transform(X_WB))
    return dataclasses.replace(placed, arm=arm)


def run_clearing_trial(trial: Trial, settings: TrialSettings, reuse: bool = True, on_attempt=None):
    """A clearing grid's trial: one :func:`~egrasp_drake.apps.clearing.run_clearing`
    run, from the trial's experiment, of the arrangement of its placement seed
    (``on_attempt``: run_clearing's, for pictures)."""
    from egrasp_drake.apps.clearing import run_clearing

    placed = trial_scenario(settings, trial)
    setup, options = trial_pick(trial, settings)
    c = settings.clearing
    return run_clearing(
        clearing_scenario(settings, trial, placed),
        setup,
        options,
        attempts=c["attempts"],
        targets=c["targets"] or None,
        placement_scenario=placed,
        cache=_DIAGRAMS if reuse else None,
        on_attempt=on_attempt,
    )


def run_vgn_trial(trial: Trial, settings: TrialSettings, reuse: bool = True, on_attempt=None):
    """A clutter-removal grid's trial: one round of
    :func:`~egrasp_drake.apps.vgn_clutter.run_round` placed by the trial's placement seed
    (``on_attempt``: run_round's, for pictures)."""
    from egrasp_drake.apps.bench.grid import VgnSettings
    from egrasp_drake.apps.vgn_clutter import run_round

    setup, options = trial_pick(trial, settings)
    return run_round(
        trial_scenario(settings, trial),
        VgnSettings(**settings.vgn),
        setup,
        options,
        cache=_DIAGRAMS if reuse else None,
        on_attempt=on_attempt,
    )


def _attempt_times(attempts) -> dict:
    """The attempts' summed timings as a row's time columns (``t_total`` not included)."""
    sums = collections.Counter()
    for a in attempts:
        for k, v in a.timings.items():
            sums[k] += v
    return dict(
        t_perception=sums.get("perception"),
        t_estimation=sums.get("estimation"),
        t_validation=sums.get("validation"),
        t_simulation=sums.get("simulation"),
        t_build=sums.get("build"),
    )


def _vgn_row(r) -> dict:
    """A round's columns of its row: every placed object cleared is the trial's success."""
    ok = r.successes == len(r.placed)
    return dict(
        outcome="success" if ok else "incomplete",
        success=int(ok),
        failure_stage="" if ok else "incomplete",
        reason=f"cleared {r.successes} of {len(r.placed)} objects in {len(r.attempts)} attempts; "
        f"ended: {r.end}",
        **_attempt_times(r.attempts),
        t_total=r.t_wall,
        result_json=json.dumps(r.to_dict()),
    )


def _clearing_row(r) -> dict:
    """A clearing run's columns of its row: every target cleared is the trial's success."""
    return dict(
        outcome="success" if r.success else "incomplete",
        success=int(r.success),
        failure_stage="" if r.success else "incomplete",
        reason=f"cleared {r.successes} of {len(r.targets)} targets in {len(r.attempts)} attempts",
        **_attempt_times(r.attempts),
        t_total=r.t_wall,
        result_json=json.dumps(r.to_dict()),
    )


def trial_json(trial: Trial, settings: TrialSettings) -> str:
    """Everything needed to re-run the trial (``egrasp demo --replay``)."""
    return json.dumps(
        {"trial": dataclasses.asdict(trial), "settings": dataclasses.asdict(settings)}
    )


def run_trial(trial: Trial, settings: TrialSettings, reuse: bool = True) -> dict:
    """Run one trial; returns its database row (never raises for a failed pick;
    an unexpected exception becomes outcome ``error`` with the traceback)."""
    from egrasp_drake.apps.pick import run_pick

    t0, c0 = time.perf_counter(), time.process_time()
    row = {
        **_trial_key(trial),
        "code_version": settings.code_version,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "trial_json": trial_json(trial, settings),
    }
    try:
        if settings.clearing:
            r = run_clearing_trial(trial, settings, reuse)
        elif settings.vgn:
            r = run_vgn_trial(trial, settings, reuse)
        else:
            scenario = trial_scenario(settings, trial)
            setup, options = trial_pick(trial, settings)
            r = run_pick(scenario, None, setup, options, cache=_DIAGRAMS if reuse else None)
    # a bug or a broken scene: stored, counted as a failure, shown in the report.  A failed
    # internal check of Drake's (DRAKE_DEMAND) reaches Python as SystemExit: caught too, or one
    # trial (a simulation that diverged) would end the whole grid, and every resume with it
    except (Exception, SystemExit) as exc:
        tb = traceback.format_exc(limit=6)
        if isinstance(exc, SystemExit):
            _DIAGRAMS.clear()  # (Drake stopped mid-computation: the next trial builds afresh)
        row.update(
            outcome="error",
            success=0,
            failure_stage="error",
            reason=error_reason(exc),
            t_total=time.perf_counter() - t0,
            t_cpu=time.process_time() - c0,
            finished_at=time.time(),
            result_json=json.dumps({"traceback": tb}),
        )
        return row
    if settings.clearing or settings.vgn:
        part = _clearing_row(r) if settings.clearing else _vgn_row(r)
        row.update(**part, t_cpu=time.process_time() - c0, finished_at=time.time())
        return row
    t = r.timings
    row.update(
        outcome=r.outcome,
        success=int(r.success),
        failure_stage="" if r.success else r.outcome,
        reason=r.reason,
        lifted_height=r.lifted_height,
        distance=r.distance,
        width=r.width,
        t_perception=t.get("perception"),
        t_estimation=t.get("estimation"),
        t_validation=t.get("validation"),
        t_simulation=t.get("simulation"),
        t_build=t.get("build"),
        t_total=t.get("total"),
        t_cpu=time.process_time() - c0,
        finished_at=time.time(),
        result_json=json.dumps(r.to_dict()),
    )
    return row


def error_reason(exc: BaseException) -> str:
    """A trial's exception as its stored reason; a failed internal check of Drake's names
    what it most likely means."""
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, SystemExit) and str(exc).startswith("Failure at"):
        text = f"Drake's internal check failed ({exc})"
        if "AllFinite" in str(exc):
            text += ": the simulated state became non-finite, the simulation diverged"
    return text


def run_trial_on_ray(trial: Trial, settings: TrialSettings, reuse: bool = True) -> dict:
    """:func:`run_trial` as a Ray task: its row also names the Ray node it ran on (``node``)."""
    import ray

    row = run_trial(trial, settings, reuse)
    row["node"] = ray.get_runtime_context().get_node_id()
    return row


def _trial_key(trial: Trial) -> dict:
    """The columns of a trial's row that say which trial it is (its key and its cell)."""
    return {
        "grid": trial.grid,
        "method": trial.method,
        "cell": trial.cell,
        "idx": trial.index,
        "object": trial.object,
        "bin": trial.bin.name,
        "bin_min": trial.bin.min,
        "bin_max": trial.bin.max,
        "noise": trial.noise,
        "placement_seed": trial.placement_seed,
        "noise_seed": trial.noise_seed,
    }


def error_row(trial: Trial, settings: TrialSettings, reason: str) -> dict:
    return {
        **_trial_key(trial),
        "outcome": "error",
        "success": 0,
        "failure_stage": "error",
        "reason": reason,
        "code_version": settings.code_version,
        "finished_at": time.time(),
        "trial_json": trial_json(trial, settings),
    }


def limit_threads() -> None:
    """One BLAS/OpenMP thread in this process (call before numpy/torch load their pools)."""
    for v in THREAD_VARS:
        os.environ[v] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _init_pool_worker(parent_pid: int) -> None:
    limit_threads()

    def watch():  # exit when the driver is gone (kill -9 leaves no one to tell us)
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


# ---------------------------------------------------------------------------
# the driver


@dataclass
class RunSummary:
    total: int  # trials in the grid for these methods
    already: int  # stored before this run
    ran: int  # stored by this run
    duplicates: int  # results of trials stored twice (ignored)
    successes: int  # among those run now
    wall: float
    workers: int
    backend: str
    taken: int = 0  # left to (stored or held by) another run on the same database

    @property
    def rate_per_min(self) -> float:
        return 60.0 * self.ran / self.wall if self.wall > 0 else 0.0


def preflight(grid: Grid, methods: list[str]) -> None:
    """Unknown or unloadable methods, a broken scenario, a target without a
    random placement: found here, before any trial runs."""
    from egrasp_drake.apps.bench.grid import check_methods
    from egrasp_drake.methods.registry import make_method
    from egrasp_drake.systems.scenario import load_scenario

    check_methods(methods)
    sc = load_scenario(grid.scenario)
    gripper = sc.gripper.gripper_spec
    for m in methods:
        make_method(m, gripper)
    if grid.vgn is not None:  # (the pool's poses are placed by apps.vgn_clutter)
        if not sc.objects:
            raise GridError(f"{grid.source}: key 'scenario': {sc.source}: no objects to place")
        if not sc.cameras or sc.cameras[0].mode != "fixed":
            raise GridError(
                f"{grid.source}: key 'scenario': {sc.source}: the protocol observes with a "
                "fixed camera, listed first"
            )
    elif not sc.objects or sc.objects[0].placement is None:
        raise GridError(
            f"{grid.source}: key 'scenario': {sc.source}: the first object (the target) needs a "
            "random 'placement'"
        )


def run_grid(
    grid: Grid,
    store: ResultStore,
    *,
    methods: list[str] | None = None,
    trials: int | None = None,
    workers: int | None = None,
    ray: str | None = None,
    progress: Progress | None = None,
    reuse: bool = True,
    max_trials: int | None = None,
    log: Callable[[str], None] | None = None,
) -> RunSummary:
    """Run every trial of ``grid`` for ``methods`` not yet in ``store``.

    ``workers`` defaults to ``os.cpu_count()``; ``ray`` is None (a local
    process pool), ``"auto"`` (start a local Ray on 127.0.0.1 with
    ``workers`` CPUs) or the address of an existing cluster.
    ``max_trials`` stops after that many new trials (for measurements).
    Trials are planned lazily (a grid of 10^9 trials costs nothing to start)
    and claimed in ``store`` one by one as they are submitted, so other runs
    on the same database share the work (the log says so).
    """
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    methods = list(methods or grid.methods)
    preflight(grid, methods)
    store.register_grid(grid.name, grid.fingerprint(), grid.spec())
    settings = TrialSettings.from_grid(grid)
    total = grid.count_trials(methods, trials)
    done = store.done_keys(grid.name)
    already = grid.count_stored(done, methods, trials)
    workers = int(workers or os.cpu_count() or 1)
    backend = "pool" if ray is None else f"ray {ray}"

    counts = {"ran": 0, "dup": 0, "ok": 0, "db_failed": False, "taken": 0}

    def on_result(row: dict) -> None:
        if counts["db_failed"]:  # the database failed earlier: finished rows go to the pending file
            store.save_pending([row])
            return
        try:
            new = store.add(row)
        except DatabaseError:  # (store.add saved this row to the pending file)
            counts["db_failed"] = True
            raise
        if new:
            counts["ran"] += 1
            counts["ok"] += int(row["success"])
        else:
            counts["dup"] += 1
        if progress is not None:
            progress.update(bool(row["success"]) if new else None)

    t0 = time.perf_counter()
    others = store.start_run()
    if others:
        log(
            f"another egrasp bench run is using {store.path} ({_runs_text(others)}): the runs "
            "share its trials, each taking the next trial no other run has taken"
        )
    try:
        todo = _claimed(grid.iter_trials(methods, trials), done, store, max_trials, counts)
        first = next(todo, None)
        if first is not None:
            n_todo = total - already if max_trials is None else min(max_trials, total - already)
            log(
                f"{n_todo} trials to run ({already} of {total} already stored) with "
                f"{workers} {'Ray CPUs' if ray else 'worker processes'}"
            )
            runner = _run_ray if ray is not None else _run_pool
            if progress is not None:
                progress.start(
                    total=total, done=already, successes=store.successes(grid.name, methods)
                )
            try:
                runner(
                    itertools.chain([first], todo), settings, workers, on_result, reuse, ray, log
                )
            finally:
                if progress is not None:
                    progress.finish()
        elif not counts["taken"]:
            log(f"nothing to run: all {total} trials are stored in {store.path}")
    finally:
        try:
            store.end_run()
        except DatabaseError:  # (the database failed: the claims lapse with the heartbeat)
            pass
    if counts["taken"]:
        log(
            f"{counts['taken']} trials were left to the other run(s) on {store.path}, which store "
            "them as they finish; re-run this command afterwards to check nothing is missing"
        )
    return RunSummary(
        total,
        already,
        counts["ran"],
        counts["dup"],
        counts["ok"],
        time.perf_counter() - t0,
        workers,
        backend,
        counts["taken"],
    )


def _claimed(trials, done: set, store: ResultStore, max_trials: int | None, counts: dict):
    """The trials this run takes, lazily (at most ``max_trials``): ones stored
    when the run started are skipped; of the others, each is claimed in the
    database, and one stored or held by another live run since is counted in
    ``counts["taken"]`` and skipped."""
    n = 0
    for t in trials:
        if max_trials is not None and n >= max_trials:
            return
        if (t.method, t.cell, t.index) in done:
            continue
        if store.claim(*t.key):
            n += 1
            yield t
        else:
            counts["taken"] += 1


def _runs_text(runs: list[dict]) -> str:
    return "; ".join(
        f"pid {r['pid']} on {r['host']} since "
        f"{time.strftime('%H:%M:%S', time.localtime(r['started_at']))}"
        for r in runs
    )


class _TrialQueue:
    """The trials still to submit: retried ones first, then the next of a lazy
    iterator (taken only when needed: taking a trial claims it)."""

    _NONE = object()

    def __init__(self, trials):
        self._fresh = iter(trials)
        self._retried: collections.deque = collections.deque()
        self._peeked = self._NONE

    def __bool__(self) -> bool:
        if self._retried or self._peeked is not self._NONE:
            return True
        self._peeked = next(self._fresh, self._NONE)
        return self._peeked is not self._NONE

    def popleft(self) -> Trial:
        if self._retried:
            return self._retried.popleft()
        if not self:
            raise IndexError("no trial left")
        t, self._peeked = self._peeked, self._NONE
        return t

    def appendleft(self, trial: Trial) -> None:
        self._retried.appendleft(trial)


def _run_inline(todo, settings, on_result, reuse):
    limit_threads()
    for t in todo:
        on_result(run_trial(t, settings, reuse))


def _run_pool(todo, settings, workers, on_result, reuse, _ray, log):
    import multiprocessing as mp

    if workers == 1 and os.environ.get("EGRASP_BENCH_INLINE") == "1":
        return _run_inline(todo, settings, on_result, reuse)
    ctx = mp.get_context("spawn")  # no fork of a process holding VTK/Drake/threads
    pending = _TrialQueue(todo)
    attempts: collections.Counter = collections.Counter()
    saved_env = {v: os.environ.get(v) for v in THREAD_VARS}
    for v in THREAD_VARS:  # inherited by the spawned workers before numpy loads
        os.environ[v] = "1"
    try:
        while pending:
            inflight: dict = {}
            broken = False
            with ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_init_pool_worker, initargs=(os.getpid(),)
            ) as ex:
                try:
                    while pending or inflight:
                        while pending and len(inflight) < 2 * workers:
                            t = pending.popleft()
                            inflight[ex.submit(run_trial, t, settings, reuse)] = t
                        finished, _ = wait(inflight, return_when=FIRST_COMPLETED)
                        for f in finished:
                            if f.exception() is not None:
                                if isinstance(f.exception(), BrokenProcessPool):
                                    broken = True
                                    continue
                                raise f.exception()
                            t = inflight.pop(f)
                            on_result(f.result())
                        if broken:
                            break
                except BaseException:
                    for f in inflight:
                        f.cancel()
                    # finished results still in hand are stored before leaving
                    for f in list(inflight):
                        if f.done() and not f.cancelled() and f.exception() is None:
                            try:
                                on_result(f.result())
                            except DatabaseError:
                                pass
                    raise
                if broken:
                    for f, t in inflight.items():
                        if f.done() and not f.cancelled() and f.exception() is None:
                            on_result(f.result())
                            continue
                        attempts[t.key] += 1
                        if attempts[t.key] >= MAX_ATTEMPTS:
                            on_result(
                                error_row(
                                    t,
                                    settings,
                                    f"a worker process died {MAX_ATTEMPTS} times while "
                                    "running this trial (killed, or crashed in native code)",
                                )
                            )
                        else:
                            pending.appendleft(t)
                    log(
                        "a worker process died; restarting the pool and re-running "
                        f"{len(inflight)} unfinished trial(s)"
                    )
    finally:
        for v, val in saved_env.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val


#: The local Ray this process started: its private temp dir and watchdog.
_LOCAL_RAY: dict = {}


def _start_watchdog() -> str:
    """A private (0700) temp dir for a local Ray, and a watchdog process that
    kills what is left of Ray and removes the dir when this process ends,
    even by ``kill -9`` (see :mod:`._ray_watchdog`; Linux, which has /proc)."""
    base = tempfile.gettempdir()
    if len(base) > 40:  # (Ray's unix sockets under it must stay within 107 characters)
        base = "/tmp"
    # Ray makes its temp dir world-writable (0777): it goes inside our own 0700 one
    private = tempfile.mkdtemp(prefix="egrasp-ray-", dir=base)
    _LOCAL_RAY["temp_dir"] = private
    if os.path.isdir("/proc"):
        script = os.path.join(os.path.dirname(__file__), "_ray_watchdog.py")
        # its own session: the Ctrl-C that stops the driver must not stop the cleanup
        _LOCAL_RAY["watchdog"] = subprocess.Popen(
            [sys.executable, script, str(os.getpid()), private],
            stdin=subprocess.PIPE,
            start_new_session=True,
        )
    return os.path.join(private, "ray")


def ray_shutdown(ray) -> None:
    """Stop Ray; a local one's watchdog then kills what is left and removes its temp dir."""
    ray.shutdown()
    watchdog = _LOCAL_RAY.pop("watchdog", None)
    temp_dir = _LOCAL_RAY.pop("temp_dir", None)
    if watchdog is not None:
        watchdog.stdin.close()  # (EOF: its signal to clean up)
        watchdog.wait(timeout=60)
    elif temp_dir is not None:
        shutil.rmtree(temp_dir, ignore_errors=True)


def is_loopback_address(address: str) -> bool:
    """Whether a Ray address (``HOST:PORT``, ``[V6]:PORT`` or ``HOST``) names this machine's
    loopback interface."""
    host = address.split("://", 1)[-1]
    if host.startswith("["):
        host = host[1:].split("]", 1)[0]
    elif host.count(":") == 1:
        host = host.split(":", 1)[0]
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def ray_init(address: str, workers: int, log):
    """Connect to Ray: ``auto`` starts a local instance bound to 127.0.0.1 (no
    dashboard) in a private temp dir, cleaned up when this process ends (see
    :func:`_start_watchdog`); anything else is the address (``HOST:PORT`` of
    its GCS) of an existing cluster, which this process joins as a driver on
    the node it runs on.  A loopback address (a cluster on this machine, as
    the tests start) is joined as 127.0.0.1, without Ray looking for the
    machine's network address."""
    loopback = address == "auto" or is_loopback_address(address)
    if loopback:
        # Ray resolves a node IP of 127.0.0.1 to the machine's LAN address (and
        # then listens on all interfaces, or looks for the cluster there) unless
        # "clusters" are disabled, as on macOS/Windows; with them disabled every
        # server binds to, and every address resolves to, 127.0.0.1.
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    try:
        import ray
        import ray._private.ray_constants as ray_constants
    except ImportError:
        raise GridError("--ray needs Ray: pip install -e '.[distributed]'") from None
    env = {"env_vars": {v: "1" for v in THREAD_VARS}}
    if loopback:
        ray_constants.ENABLE_RAY_CLUSTER = False  # (read at import; ray may be imported already)
    if address == "auto":
        temp_dir = _start_watchdog()
        try:
            ray.init(
                address="local",
                num_cpus=workers,
                include_dashboard=False,
                _node_ip_address="127.0.0.1",
                runtime_env=env,
                log_to_driver=False,
                configure_logging=False,
                _temp_dir=temp_dir,
            )
        except BaseException:
            ray_shutdown(ray)
            raise
        ips = {n["NodeManagerAddress"] for n in ray.nodes()}
        if ips != {"127.0.0.1"}:
            ray_shutdown(ray)
            raise GridError(
                f"the local Ray came up on {sorted(ips)}, not 127.0.0.1 only; refusing to run "
                "(start a cluster yourself with `ray start --head --node-ip-address 127.0.0.1` "
                "and pass its address to --ray)"
            )
        log(f"started a local Ray on 127.0.0.1 with {workers} CPUs")
    else:
        try:
            ray.init(
                address=address,
                runtime_env=env,
                log_to_driver=False,
                **({"_node_ip_address": "127.0.0.1"} if loopback else {}),
            )
        except ConnectionError as exc:
            raise GridError(
                f"--ray {address}: cannot join the Ray cluster there ({exc}); start it with "
                "`ray start --head` (see the README's harness section) or pass its GCS address"
            ) from None
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        log(
            f"connected to the Ray cluster at {address}: {len(nodes)} nodes, "
            f"{ray.cluster_resources().get('CPU', 0):g} CPUs"
        )
    return ray


def node_report(scenario: str) -> dict:
    """What this Ray node would run the trials with: its egrasp version and
    the SHA-256 of the grid's scenario as this node reads it (a Ray task, one
    on each node, before the grid: :func:`check_nodes`)."""
    import hashlib

    import ray

    from egrasp_drake.apps.bench.grid import _scenario_text

    ctx = ray.get_runtime_context()
    return {
        "node": ctx.get_node_id(),
        "host": socket.gethostname(),
        "code_version": code_version(),
        "scenario_sha": hashlib.sha256(_scenario_text(scenario).encode()).hexdigest(),
        "temp_dir": ctx.get_temp_dir(),
        "temp_private": owner_only(ctx.get_temp_dir()),
    }


def owner_only(path: str) -> bool:
    """Whether other users cannot reach ``path``: it or a folder above it
    gives others no access (mode ``o-rwx``: Ray's own folders inside are
    world-writable, 0777, and harmless only there)."""
    p = os.path.abspath(path)
    while True:
        try:
            if not os.stat(p).st_mode & 0o007:
                return True
        except OSError:
            pass
        parent = os.path.dirname(p)
        if parent == p:
            return False
        p = parent


def node_problems(reports: list[dict], settings: TrialSettings, scenario_sha: str) -> list[str]:
    """Why the nodes of ``reports`` (:func:`node_report`) cannot run the
    driver's trials: another egrasp version, or another (or no) scenario file
    at the grid's path.  Empty when they all can."""
    problems = []
    for r in reports:
        where = f"Ray node {r['node'][:12]} on {r['host']}"
        if r["code_version"] != settings.code_version:
            problems.append(
                f"{where} runs egrasp {r['code_version']}, the driver {settings.code_version}"
            )
        if r["scenario_sha"] != scenario_sha:
            problems.append(
                f"{where} has no scenario {settings.scenario!r}, or another one than the driver's"
            )
    return problems


def check_nodes(ray, settings: TrialSettings, log) -> None:
    """Before the grid, one small task on every Ray node with CPUs: each must
    run the driver's egrasp version and read the same scenario at the same
    path (every node needs the same checkout, at the same path), else
    :class:`GridError` names the node and what differs."""
    import hashlib

    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    from egrasp_drake.apps.bench.grid import _scenario_text

    nodes = [
        n["NodeID"]
        for n in ray.nodes()
        if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0
    ]
    task = ray.remote(num_cpus=0, max_retries=MAX_ATTEMPTS - 1)(node_report)
    refs = [
        task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n, soft=False)).remote(
            settings.scenario
        )
        for n in nodes
    ]
    reports = ray.get(refs, timeout=600)
    problems = node_problems(
        reports, settings, hashlib.sha256(_scenario_text(settings.scenario).encode()).hexdigest()
    )
    if problems:
        raise GridError(
            "the Ray cluster cannot run this grid: "
            + "; ".join(problems)
            + ". Check out the driver's "
            "commit at the same path on every node and `pip install -e .[distributed]` there"
        )
    log(
        f"checked {len(nodes)} Ray nodes: egrasp {settings.code_version} and the grid's scenario "
        "on each"
    )
    for r in reports:
        if not r["temp_private"]:
            log(
                f"warning: Ray node {r['node'][:12]} on {r['host']} keeps its files in "
                f"{r['temp_dir']}, which other users of that machine can reach (Ray makes its "
                "folders world-writable); start its `ray start` with --temp-dir inside a folder "
                "of mode 0700"
            )


def _run_ray(todo, settings, workers, on_result, reuse, address, log):
    ray = ray_init(address, workers, log)
    try:
        check_nodes(ray, settings, log)
        cpus = int(ray.cluster_resources().get("CPU", workers)) or workers
        remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1)(run_trial_on_ray)
        pending = _TrialQueue(todo)
        inflight: dict = {}
        while pending or inflight:
            while pending and len(inflight) < 2 * cpus:
                t = pending.popleft()
                inflight[remote.remote(t, settings, reuse)] = t
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                t = inflight.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:  # the task's worker died MAX_ATTEMPTS times
                    row = error_row(t, settings, f"Ray task failed: {type(exc).__name__}: {exc}")
                on_result(row)
    finally:
        ray_shutdown(ray)
