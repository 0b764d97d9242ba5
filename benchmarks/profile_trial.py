"""Where a benchmark trial's CPU goes: per stage and per simulated phase.

``python benchmarks/profile_trial.py [--grid paper_table1] [--trials 20] [--method adaptive]
[--physics reference|fast]``

Runs ``--trials`` trials of the grid exactly as a harness worker does (one
thread, the pick diagram of an object built once and reused: a first,
unprofiled trial of each object builds it), spread over the grid's cells
(objects, distance bins, noise levels; index 0 of each), and measures each
trial's CPU time (``time.process_time``) in:

- ``init``: the trial's set-up before the first step (a fresh context, the
  placement, the observation joints' IK, the simulator's initialisation);
- the computations of the controller at the observations: ``render`` (the
  wrist camera's depth and label images), ``extraction`` (clouds from them,
  the noise), ``look`` (the second look's IK), ``estimation``
  (``estimate()``), ``validation`` (IK and collision queries of the candidates);
- the simulated phases, the controller's stages: ``wait`` (settling before the
  first observation), ``look`` (moving to the second view), ``approach`` (free
  space to the pregrasp), ``descend``, ``close``, ``lift``, ``hold``, and
  ``after`` (the steps past the end), each without the computations above;
- ``judge``: the rest (the outcome from the simulated object, the result).

and prints, per item, the median over the trials, its mean share of a
trial's CPU, the simulated seconds and steps per phase, and the median CPU
per simulated second.  Nothing of the trial changes (a simulator monitor reads
the controller's status after each step, the controller's stage timings are
taken in CPU time instead of wall time, and the extraction is timed; this
costs ~1 %).  The machine's load
shows in the numbers: compare items measured in one run.  ``--physics fast``
profiles the fast trial (``PickOptions.physics``); its ``steps`` also count the
controller periods at which it stops to look at the objects (no plant step).
"""

from __future__ import annotations

import os

# One thread for BLAS/OpenMP, set before numpy loads (it reads them once).
os.environ.update(
    dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
)

import argparse
import collections
import dataclasses
import time
import types

import numpy as np

PHASES = ("wait", "look", "approach", "descend", "close", "lift", "hold", "after")
COMPUTATIONS = ("render", "extraction", "look_ik", "estimation", "validation")


class TrialProfile:
    """The CPU of one trial by item (see the module docstring), filled by a simulator monitor."""

    def __init__(self):
        self.cpu = collections.Counter()
        self.sim_time = collections.Counter()
        self.steps = collections.Counter()
        self.extract_cpu = 0.0
        self.overhead = 0.0  # the monitor's own CPU (not counted in the trial's)
        self._c = time.process_time()
        self._t = None
        self._stage = None
        self._timings: dict = {}

    def monitor(self, pick, context) -> None:
        now = time.process_time()
        status = pick.diagram.GetOutputPort("status").Eval(context)
        t = context.get_time()
        delta = now - self._c
        if self._stage is None:  # after Initialize: the set-up
            self.cpu["init"] += delta
        else:
            spent = 0.0  # the controller's computations in this step
            for k, v in status.timings.items():
                d = v - self._timings.get(k, 0.0)
                if d > 0:
                    spent += d
                    if k == "perception":  # the rendering is what the extraction did not spend
                        ext, self.extract_cpu = self.extract_cpu, 0.0
                        self.cpu["extraction"] += ext
                        self.cpu["render"] += d - ext
                    else:
                        self.cpu["look_ik" if k == "look" else k] += d
            phase = (
                self._stage
                if self._stage in PHASES
                else ("after" if self._stage in ("done", "failed") else "wait")
            )
            self.cpu[phase] += max(0.0, delta - spent)
            self.sim_time[phase] += t - self._t
            self.steps[phase] += 1
        self._timings = dict(status.timings)
        self._stage = status.stage
        self._t = t
        self._c = time.process_time()  # (the monitor's own time is not the trial's)
        self.overhead += self._c - now

    def finish(self, total: float) -> None:
        self.cpu["total"] = total - self.overhead
        self.cpu["judge"] = max(
            0.0, self.cpu["total"] - sum(v for k, v in self.cpu.items() if k != "total")
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="paper_table1", help="grid YAML or name in sim/benchmarks/")
    ap.add_argument(
        "--trials", type=int, default=20, help="trials to profile (spread over the grid's cells)"
    )
    ap.add_argument("--method", default="adaptive")
    ap.add_argument(
        "--physics",
        default="reference",
        help="run_pick's physics: reference (every motion simulated; the default) or fast",
    )
    args = ap.parse_args(argv)

    from egrasp_drake.apps.bench import runner
    from egrasp_drake.apps.bench.grid import load_grid
    from egrasp_drake.apps.pick import run_pick
    from egrasp_drake.systems import pick as pick_module
    from egrasp_drake.systems.perception import TargetExtractionSystem

    runner.limit_threads()
    grid = load_grid(args.grid)
    settings = runner.TrialSettings.from_grid(grid)
    cells = grid.cells()
    picks = np.unique(
        np.linspace(0, len(cells) - 1, min(args.trials, len(cells))).round().astype(int)
    )
    trials = [grid.trial(args.method, *cells[i], 0) for i in picks]
    trials += [
        grid.trial(args.method, *cells[i % len(cells)], 1) for i in range(args.trials - len(trials))
    ]

    current: list[TrialProfile] = []
    extract = TargetExtractionSystem.extract

    def timed_extract(self, *a, **kw):  # (instrumentation: the extraction's share of perception)
        t0 = time.process_time()
        try:
            return extract(self, *a, **kw)
        finally:
            if current:
                current[0].extract_cpu += time.process_time() - t0

    TargetExtractionSystem.extract = timed_extract
    # the controller times its computations with time.perf_counter (wall time, which the load
    # inflates): here they are timed in this process's CPU time
    pick_module.time = types.SimpleNamespace(perf_counter=time.process_time)
    cache = runner._DIAGRAMS
    profiles, outcomes = [], collections.Counter()
    warmed = set()
    for trial in trials:
        scenario = runner.trial_scenario(settings, trial)
        setup, options = runner.trial_pick(trial, settings)
        # (the reference free-space motion, whatever the grid says, or the fast physics)
        options = dataclasses.replace(options, free_space="simulated", physics=args.physics)
        kw = dict(trial=setup, options=options, cache=cache)
        if (
            trial.object not in warmed
        ):  # builds the object's diagram, as a worker's first trial does
            run_pick(scenario, None, **kw)
            warmed.add(trial.object)
        prof = TrialProfile()
        current[:] = [prof]
        c0 = time.process_time()
        prof._c = c0
        r = run_pick(scenario, None, monitor=prof.monitor, **kw)
        prof.finish(time.process_time() - c0)
        profiles.append(prof)
        outcomes[r.outcome] += 1
        print(
            f"{trial.object:13s} {trial.bin.name} {1e3 * trial.noise:2.0f} mm  {r.outcome:18s} "
            f"cpu {prof.cpu['total']:.3f} s  simulated {sum(prof.sim_time.values()):.2f} s",
            flush=True,
        )

    n = len(profiles)
    totals = np.array([p.cpu["total"] for p in profiles])
    print(
        f"\n{n} trials ({args.method}, grid {grid.name}; {dict(outcomes)}), load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(
        f"CPU per trial: median {np.median(totals):.3f} s (p10 {np.percentile(totals, 10):.3f}, "
        f"p90 {np.percentile(totals, 90):.3f})\n"
    )
    print(
        f"{'item':12s} {'median CPU s':>12s} {'mean share':>10s} {'sim s':>6s} {'steps':>6s} "
        f"{'CPU/sim s':>9s}"
    )
    groups = [
        ("init", ("init",)),
        ("computations", COMPUTATIONS),
        ("simulated phases", PHASES),
        ("rest", ("judge",)),
    ]
    for title, items in groups:
        print(f"-- {title}")
        for k in items:
            cpu = np.array([p.cpu.get(k, 0.0) for p in profiles])
            share = np.mean(cpu / totals)
            line = f"{k:12s} {np.median(cpu):12.4f} {100 * share:9.1f}%"
            if k in PHASES:
                sim = np.array([p.sim_time.get(k, 0.0) for p in profiles])
                steps = np.array([p.steps.get(k, 0) for p in profiles])
                rate = [c / s for c, s in zip(cpu, sim, strict=True) if s > 0]
                rate_median = np.median(rate) if rate else 0
                line += f" {np.median(sim):6.2f} {np.median(steps):6.0f} {rate_median:9.3f}"
            print(line)
    sim_all = np.array([sum(p.cpu.get(k, 0.0) for k in PHASES) for p in profiles])
    comp_all = np.array([sum(p.cpu.get(k, 0.0) for k in COMPUTATIONS) for p in profiles])
    over = np.array([p.overhead for p in profiles])
    print(f"(the profile's own monitor: median {np.median(over):.4f} s a trial, not counted above)")
    print(
        f"\nall simulated phases: median {np.median(sim_all):.3f} s "
        f"({100 * np.mean(sim_all / totals):.0f} %); all computations: {np.median(comp_all):.3f} s "
        f"({100 * np.mean(comp_all / totals):.0f} %)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
