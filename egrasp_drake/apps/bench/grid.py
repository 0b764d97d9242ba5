"""Benchmark grids: YAML files (``sim/benchmarks/*.yaml``) loaded into typed
dataclasses, and the trials they define.

A grid names a scenario, the objects, the distance bins, the noise levels,
the number of trials per cell and the pick's success criterion::

    name: paper_table1
    scenario: ../tabletop.yaml        # relative to this file, or a name in sim/
    trials: 1000                      # per cell (object x distance x noise)
    methods: [adaptive, paper]        # default for --methods
    objects: [pen, banana, apple, bottle, can, gamepad, scissors, glasses_case]
    distances:                        # horizontal distance from the arm base (m)
      - {name: d1, min: 0.6, max: 0.8}
      - {name: d2, min: 0.8, max: 1.0}
      - {name: d3, min: 1.0, max: 1.2}
    noise_mm: [5, 10, 15]             # Gaussian sigma on each target point
    success_height: 0.20              # the object must end this far up (m)    (these four:
    lift_height: 0.22                 # how far the grasp is lifted (m)         optional, the
    lift_peak_acceleration: 4.0       # m/s^2                                   defaults of
    hold_time: 1.0                    # s                                       apps/success.py)
    seed: 0                           # the grid's base seed
    distractors_follow_bin: true      # other randomly placed objects use the bin too
    observe: look_at                  # aim the wrist camera at the bin's middle (or: fixed, the
                                      # scenario's own observation pose)
    free_space: simulated             # or kinematic: the arm's free-space moves are not simulated
                                      # (apps/pick.py, run_pick's free_space)
    physics: reference                # or fast: kinematic free space, no rendering after the
                                      # last look, the hold ended once settled (PickOptions)

A *clearing* grid (the paper's Table 3, ``paper_table3.yaml``) has a
``clearing`` section instead of ``objects``: one trial is a whole clearing
run of the scenario's objects (:mod:`egrasp_drake.apps.clearing`), and its
cells are the experiments (the arm base's side of the table) x distance bin
(the objects' placement region) x noise::

    clearing:
      targets: 20                     # the scenario's first 20 objects (0: all of them)
      attempts: 3                     # per target
      experiments:                    # the arm base, moved from the scenario's (where the
        - {name: front}               # objects are placed) to base_xyz, turned base_yaw_deg
        - {name: back, base_xyz: [1.4, 0, 0], base_yaw_deg: 180}

Every experiment of one index clears the same arrangement (its placement
seed leaves the experiment out).

A *clutter-removal* grid (the VGN / GIGA protocol, ``vgn_packed.yaml``,
``vgn_pile.yaml``) has a ``vgn`` section instead of ``objects``: one trial is a
round (:mod:`egrasp_drake.apps.vgn_clutter`, :class:`VgnSettings`), and its
one cell is the hand (``arm``: the gripper on the arm; ``floating``: the papers'
free-floating hand)::

    vgn:
      mode: packed                    # or pile
      objects_per_round: 5

A *cell* is one (object, distance bin, noise level), named
``"<object>/<bin>/<noise mm>mm"`` (``can/d2/10mm``).  Trial ``index`` of a cell
has seeds derived from the grid seed, the cell and the index only -- never
from the method -- so every method sees the same placements and noise draws:
the placement seed from (seed, object, bin, index), so the noise levels of
one object and bin also share placements; the noise seed from (seed, cell,
index).  A clutter-removal grid's rounds of one index are the same whatever the
hand (its placement seed and noise seed leave the hand out: the arm's cell), so
``vgn_packed`` and ``vgn_packed_floating`` of one seed pair round by round.

The file's keys and types are :class:`GridFile` (checked and built by
:func:`egrasp_drake.yaml_io.load_typed`, the loader the scenarios' schema
check shares).  Errors are :class:`GridError` naming the file, the line and
the key (``distances[1].max``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from egrasp_drake.apps.success import HOLD_TIME, LIFT_HEIGHT, LIFT_PEAK_ACCELERATION, SUCCESS_HEIGHT
from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.yaml_io import (
    SchemaError,
    YamlError,
    brief,
    build_typed,
    compose_yaml,
    locate,
    node_at,
)

__all__ = [
    "ClearingExperiment",
    "ClearingSettings",
    "VgnSettings",
    "DistanceBin",
    "Grid",
    "GridError",
    "GridFile",
    "GridSettings",
    "Trial",
    "load_grid",
    "grid_from_text",
    "derive_seed",
    "GRID_DIR",
]

#: The repository's ``sim/benchmarks/`` folder of grids.
GRID_DIR = Path(__file__).resolve().parents[3] / "sim" / "benchmarks"


class GridError(EgraspError):
    """A grid file or value is wrong; the message names the file and the key."""


@dataclass(frozen=True)
class DistanceBin:
    """A distance annulus around the arm base: ``min`` <= d <= ``max`` (m)."""

    name: str
    min: float
    max: float


@dataclass
class ClearingExperiment:
    """A clearing grid's experiment: the arm base at ``base_xyz`` (m, in W), turned
    ``base_yaw_deg`` about z (the objects stay placed from the scenario's base)."""

    name: str
    base_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_yaw_deg: float = 0.0


@dataclass
class ClearingSettings:
    """A clearing grid's ``clearing`` section (the module docstring)."""

    experiments: list[ClearingExperiment]
    targets: int = 0  # the scenario's first ``targets`` objects; 0: all
    attempts: int = 3  # per target


#: ``VgnSettings.mode`` values and ``VgnSettings.hand`` values.
VGN_MODES = ("packed", "pile")
#: ``arm``: the gripper on the scenario's arm; ``floating``: the papers' free-floating hand
#: (:func:`egrasp_drake.apps.vgn_clutter.hand_scenario`).
VGN_HANDS = ("arm", "floating")


@dataclass
class VgnSettings:
    """A clutter-removal grid's ``vgn`` section (:mod:`egrasp_drake.apps.vgn_clutter`):
    the scene's generation (``mode``; lengths in m, in the workspace cube whose corner is
    ``workspace_origin`` in W), the round's end after ``max_failures`` consecutive failed
    attempts, the planner's visibility threshold, the execution's pregrasp distance (the
    retreat is the grid's ``lift_height``), the depth noise model and whether the planner
    tares the depth on the table."""

    mode: str
    hand: str = "arm"
    objects_per_round: int = 5
    workspace_origin: list[float] = field(default_factory=lambda: [0.45, -0.15, 0.0])
    workspace_size: float = 0.30
    packed_xy: list[float] = field(default_factory=lambda: [0.08, 0.22])
    packed_tries: int = 12
    pile_xy: list[float] = field(default_factory=lambda: [0.10, 0.20])
    drop_height: float = 0.20
    drop_time: float = 1.0
    settle_time: float = 1.0
    box_height: float = 0.15
    max_failures: int = 2
    min_visible_pixels: int = 20
    pregrasp_distance: float = 0.05
    depth_noise: str = "dexnet"
    # measure the depth's scale on the table (whose pose the robot knows) and divide it out
    # (PickOptions.depth_tare); not the protocol's: our planner's, said in the report
    depth_tare: bool = False
    # the models a round draws from, one instance each (models.OBJECTS keys, for example the
    # project's and the YCB scans, models.YCB_OBJECTS); empty: the scenario's objects
    pool: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Trial:
    """One trial of a grid: what :func:`~egrasp_drake.apps.bench.runner.run_trial` needs."""

    grid: str
    method: str
    object: str
    bin: DistanceBin
    noise: float  # sigma, m
    index: int
    placement_seed: int
    noise_seed: int

    @property
    def cell(self) -> str:
        return cell_name(self.object, self.bin.name, self.noise)

    @property
    def key(self) -> tuple[str, str, str, int]:
        return (self.grid, self.method, self.cell, self.index)

    @property
    def trial_id(self) -> str:
        """``method/object/bin/noise/index`` (also accepted by ``egrasp demo --replay``)."""
        return f"{self.method}/{self.cell}/{self.index}"


def cell_name(obj: str, bin_name: str, noise: float) -> str:
    return f"{obj}/{bin_name}/{_mm(noise)}mm"


def _mm(noise: float) -> str:
    return f"{1e3 * noise:g}"


def derive_seed(*parts) -> int:
    """A seed in [0, 2**31) from ``parts`` (stable across runs, machines and Python versions)."""
    h = hashlib.sha256("\x1f".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(h[:8], "little") % (2**31)


@dataclass(kw_only=True)
class GridSettings:
    """What a grid file and a :class:`Grid` both hold (see the module docstring),
    with the defaults of the keys a file may leave out."""

    name: str
    scenario: str  # in a file: relative to it, or a name in sim/; in a Grid: resolved
    trials: int
    distances: list[DistanceBin]
    # in a clearing grid's file: left out; in its Grid: the experiments' names
    objects: list[str] = field(default_factory=list)
    methods: list[str] = field(default_factory=lambda: ["adaptive"])
    success_height: float = SUCCESS_HEIGHT  # (the defaults: egrasp_drake.apps.success)
    lift_height: float = LIFT_HEIGHT
    lift_peak_acceleration: float = LIFT_PEAK_ACCELERATION
    hold_time: float = HOLD_TIME
    seed: int = 0
    distractors_follow_bin: bool = True
    observe: str = "look_at"
    free_space: str = "simulated"
    physics: str = "reference"
    clearing: ClearingSettings | None = None
    vgn: VgnSettings | None = None


@dataclass(kw_only=True)
class GridFile(GridSettings):
    """The keys of a grid file and their types: the schema
    :func:`~egrasp_drake.yaml_io.build_typed` checks a file against and builds
    (a field without a default is a required key)."""

    noise_mm: list[float]  # sigmas, mm


@dataclass(kw_only=True)
class Grid(GridSettings):
    """A benchmark grid, made from a :class:`GridFile` by :func:`load_grid`: the
    noise in metres, the scenario resolved to a file path or a name in sim/."""

    noise: list[float]  # sigmas, m
    source: str = "<grid>"

    # -- cells and trials -------------------------------------------------------
    def cells(self) -> list[tuple[str, DistanceBin, float]]:
        return [(o, b, n) for o in self.objects for b in self.distances for n in self.noise]

    def trial(self, method: str, obj: str, bin: DistanceBin, noise: float, index: int) -> Trial:
        return Trial(
            self.name,
            method,
            obj,
            bin,
            noise,
            index,
            # (a clearing grid's experiments share their arrangements)
            placement_seed=derive_seed(
                self.seed,
                "placement",
                "clearing" if self.clearing else "vgn" if self.vgn else obj,
                bin.name,
                index,
            ),
            # (a clutter-removal grid's hands share their noise draws too: the arm's cell)
            noise_seed=derive_seed(
                self.seed,
                "noise",
                cell_name(VGN_HANDS[0] if self.vgn else obj, bin.name, noise),
                index,
            ),
        )

    def iter_trials(self, methods: list[str], trials: int | None = None) -> Iterator[Trial]:
        """Every trial, one at a time (a grid of 10^9 trials is never held in
        memory), ordered so that a partial run is balanced: index-major in
        blocks (every cell gets its first trials before any gets more), and
        inside a block grouped by (object, method) so a worker reuses its diagram."""
        n = self.trials if trials is None else trials
        block = 8
        for start in range(0, n, block):
            for obj in self.objects:
                for m in methods:
                    for b in self.distances:
                        for s in self.noise:
                            for i in range(start, min(n, start + block)):
                                yield self.trial(m, obj, b, s, i)

    def all_trials(self, methods: list[str], trials: int | None = None) -> list[Trial]:
        """:meth:`iter_trials` as a list."""
        return list(self.iter_trials(methods, trials))

    def count_trials(self, methods: list[str], trials: int | None = None) -> int:
        """How many trials :meth:`iter_trials` yields (without making them)."""
        return (self.trials if trials is None else trials) * len(self.cells()) * len(methods)

    def count_stored(
        self, done: set[tuple[str, str, int]], methods: list[str], trials: int | None = None
    ) -> int:
        """How many of those trials are among ``done`` ((method, cell, index) keys)."""
        n = self.trials if trials is None else trials
        cells = {cell_name(o, b.name, s) for o, b, s in self.cells()}
        return sum(1 for m, c, i in done if m in methods and c in cells and 0 <= i < n)

    def trial_from_id(self, method: str, cell: str, index: int) -> Trial:
        for o, b, n in self.cells():
            if cell_name(o, b.name, n) == cell:
                return self.trial(method, o, b, n, index)
        raise GridError(f"{self.source}: no cell {cell!r}")

    # -- identity -----------------------------------------------------------------
    def spec(self) -> dict:
        """What the trials' outcomes depend on (not the trial count nor the methods)."""
        d = dataclasses.asdict(self)
        for k in ("trials", "methods", "source"):
            d.pop(k)
        if (
            d["free_space"] == "simulated"
        ):  # (the reference: the fingerprints of grids of before the key)
            d.pop("free_space")
        if d["physics"] == "reference":  # (likewise)
            d.pop("physics")
        if d["clearing"] is None:  # (nor does a grid that clears no table)
            d.pop("clearing")
        if d["vgn"] is None:  # (likewise)
            d.pop("vgn")
        else:
            if not d["vgn"]["depth_tare"]:  # (likewise)
                d["vgn"].pop("depth_tare")
            if not d["vgn"]["pool"]:  # (likewise: the scenario's objects)
                d["vgn"].pop("pool")
        d["scenario_text"] = _scenario_text(self.scenario)
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.spec(), sort_keys=True).encode()).hexdigest()[:16]


def _scenario_text(scenario: str) -> str:
    p = Path(scenario)
    if not p.exists():
        from egrasp_drake.systems.scenario import SIM_DIR

        p = SIM_DIR / (scenario if scenario.endswith(".yaml") else scenario + ".yaml")
    try:
        return p.read_text()
    except OSError:
        return scenario


# ---------------------------------------------------------------------------
# loading


def resolve_grid_path(path_or_name: str | Path) -> Path:
    """A grid file, or the name of one in ``sim/benchmarks/`` (``quick``)."""
    p = Path(path_or_name)
    if p.exists():
        return p
    named = GRID_DIR / (p.name if p.suffix == ".yaml" else p.name + ".yaml")
    if p.parent == Path(".") and named.exists():
        return named
    known = sorted(q.stem for q in GRID_DIR.glob("*.yaml"))
    raise GridError(
        f"grid {str(path_or_name)!r}: file not found (grids in {GRID_DIR}: {', '.join(known)})"
    )


def load_grid(path_or_name: str | Path, *, check_names: bool = True) -> Grid:
    """Load and check a grid file (see the module docstring); raises
    :class:`GridError` naming the file and the key for every problem."""
    path = resolve_grid_path(path_or_name)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise GridError(f"{path}: cannot be read: {exc}") from None
    return grid_from_text(text, str(path), base_dir=path.parent, check_names=check_names)


def grid_from_text(
    text: str, src: str = "<grid>", base_dir: Path | None = None, check_names: bool = True
) -> Grid:
    """A :class:`Grid` from the YAML text of a grid file (``src`` names it in
    errors; ``scenario`` is relative to ``base_dir``): the keys and types
    checked by :func:`~egrasp_drake.yaml_io.load_typed` against
    :class:`GridFile`, then the values here."""
    try:
        root = compose_yaml(text)
        f = build_typed(root, GridFile)
    except SchemaError as exc:
        raise GridError(exc.located(src)) from None
    except YamlError as exc:
        raise GridError(f"{src}: {exc}") from None

    def fail(key, msg):
        raise GridError(f"{locate(src, node_at(root, key))}: key '{key}': {msg}")

    name = f.name.strip()
    if not name or "/" in name:
        fail("name", f"must be a non-empty name without '/', got {brief(f.name)}")
    if f.trials < 1:
        fail("trials", f"must be >= 1, got {f.trials}")
    objects = list(f.objects)
    if f.clearing is not None:
        if f.objects:
            fail("objects", "a clearing grid's cells are its clearing.experiments: leave it out")
        c = f.clearing
        if not c.experiments:
            fail("clearing.experiments", "must not be empty")
        for i, e in enumerate(c.experiments):
            if not e.name or "/" in e.name:
                fail(
                    f"clearing.experiments[{i}].name",
                    f"must be a non-empty name without '/', got {brief(e.name)}",
                )
            if len(e.base_xyz) != 3 or not all(abs(v) < 100 for v in e.base_xyz):
                fail(
                    f"clearing.experiments[{i}].base_xyz",
                    f"must be 3 coordinates within 100 m, got {brief(e.base_xyz)}",
                )
            if not -360 <= e.base_yaw_deg <= 360:
                fail(
                    f"clearing.experiments[{i}].base_yaw_deg",
                    f"must be within +-360 deg, got {e.base_yaw_deg}",
                )
        objects = [e.name for e in c.experiments]
        if len(set(objects)) != len(objects):
            fail("clearing.experiments", f"names must be unique, got {brief(objects)}")
        if c.attempts < 1:
            fail("clearing.attempts", f"must be >= 1, got {c.attempts}")
        if c.targets < 0:
            fail("clearing.targets", f"must be >= 0 (0: every object), got {c.targets}")
    if f.vgn is not None:
        if f.objects or f.clearing is not None:
            fail("objects", "a clutter-removal grid's cell is its vgn.hand: leave objects out")
        objects = [_check_vgn(f.vgn, fail)]
    for key, items in (("objects", objects), ("methods", f.methods)):
        if not items:
            fail(key, "must not be empty")
        for i, x in enumerate(items):
            if not x:
                fail(f"{key}[{i}]", f"expected a name, got {brief(x)}")
        if len(set(items)) != len(items):
            fail(key, f"has duplicates: {brief(items)}")
    if check_names:
        from egrasp_drake.systems import models

        for i, o in enumerate(f.objects if f.clearing is None and f.vgn is None else ()):
            if o not in models.OBJECTS:
                fail(
                    f"objects[{i}]",
                    f"unknown object {brief(o)}; known: {', '.join(sorted(models.OBJECTS))}",
                )
        check_methods(f.methods, f"{src}: key 'methods'")
    for i, b in enumerate(f.distances):
        if not 0 < b.min < b.max:
            fail(f"distances[{i}]", f"needs 0 < min < max (m), got min {b.min}, max {b.max}")
        if not b.name or "/" in b.name:
            fail(
                f"distances[{i}].name", f"must be a non-empty name without '/', got {brief(b.name)}"
            )
    if not f.distances:
        fail("distances", "must not be empty")
    if len({b.name for b in f.distances}) != len(f.distances):
        fail("distances", "bin names must be unique")
    for i, n in enumerate(f.noise_mm):
        if not 0 <= n < 1000:
            fail(f"noise_mm[{i}]", f"must be a sigma in mm, 0 <= sigma < 1000, got {n}")
    noise = [n / 1e3 for n in f.noise_mm]
    if not noise:
        fail("noise_mm", "must not be empty")
    if len({_mm(n) for n in noise}) != len(noise):
        fail("noise_mm", "has duplicates")
    for k in ("success_height", "lift_height", "lift_peak_acceleration", "hold_time"):
        if not getattr(f, k) > 0:
            fail(k, f"must be > 0, got {getattr(f, k)}")
    if f.observe not in ("look_at", "fixed"):
        fail("observe", f"must be 'look_at' or 'fixed', got {brief(f.observe)}")
    if f.free_space != "simulated":  # (the default needs no check, nor apps.pick's Drake imports)
        from egrasp_drake.apps.pick import FREE_SPACE

        if f.free_space not in FREE_SPACE:
            fail("free_space", f"must be one of {', '.join(FREE_SPACE)}, got {brief(f.free_space)}")
    if f.physics != "reference":
        from egrasp_drake.apps.pick import PHYSICS

        if f.physics not in PHYSICS:
            fail("physics", f"must be one of {', '.join(PHYSICS)}, got {brief(f.physics)}")
    if f.success_height > f.lift_height:
        fail(
            "success_height",
            f"{f.success_height} m can never be reached with lift_height {f.lift_height} m",
        )
    settings = {k.name: getattr(f, k.name) for k in dataclasses.fields(GridSettings)}
    settings.update(
        name=name, scenario=_resolve_scenario(f.scenario, base_dir, src), objects=objects
    )
    return Grid(**settings, noise=noise, source=src)


def _check_vgn(v: VgnSettings, fail) -> str:
    """Checks a ``vgn`` section's values (``fail(key, message)`` raises); returns its cell."""
    from egrasp_drake.systems.depth_noise import DEPTH_NOISE_MODELS

    if v.mode not in VGN_MODES:
        fail("vgn.mode", f"must be one of {', '.join(VGN_MODES)}, got {brief(v.mode)}")
    if v.hand not in VGN_HANDS:
        fail("vgn.hand", f"must be one of {', '.join(VGN_HANDS)}, got {brief(v.hand)}")
    for k in ("objects_per_round", "packed_tries", "max_failures", "min_visible_pixels"):
        if getattr(v, k) < 1:
            fail(f"vgn.{k}", f"must be >= 1, got {getattr(v, k)}")
    if len(v.workspace_origin) != 3 or not all(abs(x) < 100 for x in v.workspace_origin):
        fail(
            "vgn.workspace_origin", f"must be 3 coordinates within 100 m, got {v.workspace_origin}"
        )
    if not 0.05 <= v.workspace_size <= 2.0:
        fail("vgn.workspace_size", f"must be in [0.05, 2] m, got {v.workspace_size}")
    for k in ("packed_xy", "pile_xy"):
        r = getattr(v, k)
        if len(r) != 2 or not 0 <= r[0] < r[1] <= v.workspace_size:
            fail(
                f"vgn.{k}",
                f"must be [lo, hi] with 0 <= lo < hi <= workspace_size {v.workspace_size} m, "
                f"got {r}",
            )
    for k in ("drop_height", "drop_time", "settle_time", "box_height", "pregrasp_distance"):
        if not getattr(v, k) > 0:
            fail(f"vgn.{k}", f"must be > 0, got {getattr(v, k)}")
    if v.depth_noise not in DEPTH_NOISE_MODELS:
        fail("vgn.depth_noise", f"must be one of {DEPTH_NOISE_MODELS}, got {brief(v.depth_noise)}")
    if v.pool:
        from egrasp_drake.systems import models

        unknown = [m for m in v.pool if m not in models.OBJECTS]
        if unknown:
            fail("vgn.pool", f"unknown models {unknown}; the models are {sorted(models.OBJECTS)}")
        twice = sorted({m for m in v.pool if v.pool.count(m) > 1})
        if twice:
            fail("vgn.pool", f"lists {twice} more than once (one instance a model)")
        if len(v.pool) < v.objects_per_round:
            fail(
                "vgn.pool",
                f"has {len(v.pool)} models, fewer than objects_per_round {v.objects_per_round}",
            )
    return v.hand


def _resolve_scenario(text: str, base_dir: Path | None, src: str) -> str:
    from egrasp_drake.systems.scenario import SIM_DIR

    p = Path(text)
    if base_dir is not None and not p.is_absolute() and (base_dir / p).exists():
        return str((base_dir / p).resolve())
    if p.is_absolute() and p.exists():
        return str(p)
    if (SIM_DIR / (text if text.endswith(".yaml") else text + ".yaml")).exists():
        return text
    raise GridError(
        f"{src}: key 'scenario': no scenario {brief(text)} (relative to {base_dir}, or a name in "
        f"{SIM_DIR})"
    )


def check_methods(methods: list[str], where: str = "--methods") -> None:
    """Raise :class:`GridError` for a method that is not registered."""
    from egrasp_drake.methods.registry import method_names

    known = method_names()
    for m in methods:
        if m not in known:
            raise GridError(f"{where}: unknown grasp method {brief(m)}; known: {', '.join(known)}")
