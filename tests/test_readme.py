"""The README's promises: every example in it runs as written, and its set-up
is two commands that install what they say.

Every fenced ``bash`` line, ``python`` block and ``yaml`` block of README.md
becomes one test, run in document order in one fresh folder (the
repository's ``sim/`` and ``benchmarks/`` linked into it, as in a clone), so a block can use the
files an earlier one wrote.  A ``bash`` line must exit with the status its
comment states (``exit 1``), else 0, without a traceback, and every file it
writes must be ignored by the repository's ``.gitignore``.  A ``yaml`` block
whose first line is ``# file: NAME`` is written to NAME.

The few examples not run exactly as written are listed below, each with its
reason: :data:`NOT_RUN`, :data:`SHORTENED` (run with extra arguments) and
:data:`SLOW` (run by ``make test-slow`` only).  A README line that is in none
of them is run as written.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
BIN = Path(sys.executable).parent

#: README lines not run, and why
NOT_RUN = {
    "make test": "it is this test run (CI runs it: test_ci_runs_the_readme_test_command)",
    ".venv/bin/pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu": (
        "it downloads torch and the tests run offline (test_make_test_installs_the_test_extras "
        "checks what make test installs)"
    ),
    "egrasp estimate --rgbd frame.npz --prompt 540,360 --segmenter mobilesam --checkpoint "
    "mobile_sam.pt": "it needs the reader's own frame and MobileSAM's weights, which the "
    "project does not ship "
    "(tests/real/test_mobilesam.py tests that backend)",
}
#: README lines run with extra arguments: (arguments, why)
SHORTENED = {
    "python benchmarks/bench_scaling.py --json report/scaling.json": (
        ["--max-points", "100000", "--repeats", "1"],
        "the 10M-point environment takes seconds a run; clouds up to 100k show the command runs",
    ),
    "egrasp bench --grid paper_table1 --methods adaptive,paper,antipodal,pointnet --db "
    "table1.sqlite": (
        ["--max-new", "1"],
        "the grid is 288,000 trials (days); one trial shows that the command runs, and "
        "writes the database the report line reads",
    ),
    "egrasp bench --grid paper_table1 --methods adaptive,paper,antipodal,pointnet --ray auto --db "
    "table1.sqlite": (
        ["--max-new", "1", "--workers", "1"],
        "as above, on one Ray worker",
    ),
    "egrasp bench --grid paper_table2 --db table2.sqlite": (
        ["--max-new", "1"],
        "the grid is 480 trials (an hour); one trial shows that the command runs, and writes "
        "the database the report line reads (tests/bench/test_store_report.py checks the "
        "Table 2 layout)",
    ),
    "python benchmarks/bench_clutter.py --seeds 100-129 --grasps --json out/clutter.json": (
        ["--seeds", "100"],
        "the 30 scenes take minutes; one scene shows that the command runs "
        "(tests/estimation/test_clutter_frames.py checks the segmenter on the bundled clutter "
        "frame)",
    ),
    "python benchmarks/bench_truth.py --seeds 100,101,102 --methods adaptive,paper": (
        ["--seeds", "100", "--kinds", "box", "--methods", "adaptive"],
        "the 576 scenes take minutes; one shape of one seed shows that the command runs (the "
        "default tests run seed 102 in full: tests/grasp_systems/test_truth_suite.py)",
    ),
}
SHORTENED[
    "egrasp bench --grid paper_table3 --methods adaptive,paper,antipodal,pointnet --workers 1 "
    "--db table3.sqlite"
] = (
    ["--max-new", "1"],
    "one clearing run (adaptive, front: 3-4 CPU minutes) shows that the command runs, and "
    "writes the database the next two lines read",
)
#: README lines run only by `make test-slow`, and why
SLOW = {
    "egrasp bench --grid vgn_packed --methods adaptive --trials 50 --workers 1 --db vgn.sqlite": (
        "50 rounds take minutes (tests/bench/test_vgn_clutter.py runs a short round through the "
        "same command)"
    ),
    "egrasp bench --grid vgn_pile --methods adaptive --trials 50 --workers 1 --db vgn.sqlite": (
        "likewise, and a pile round costs about 20 CPU s"
    ),
    "egrasp bench --grid vgn_packed_tared --methods adaptive --trials 50 --workers 1 --db "
    "vgn.sqlite": (
        "50 rounds take minutes (tests/bench/test_vgn_clutter.py checks that the tared grids "
        "are the protocol's with the tare, and runs a short round)"
    ),
    "egrasp bench --grid vgn_pile_tared --methods adaptive --trials 50 --workers 1 --db "
    "vgn.sqlite": "as the line above, piled",
    "egrasp bench --grid vgn_packed_floating_tared --methods adaptive --trials 50 --workers 1 "
    "--db vgn.sqlite": "as vgn_packed_tared's, with the free-floating hand "
    "(tests/bench/test_vgn_clutter.py runs a short round with it through the same command)",
    "egrasp bench --grid vgn_packed_ycb_floating_tared --methods adaptive --trials 50 "
    "--workers 1 --db vgn.sqlite": "as vgn_packed_floating_tared's, the YCB scans in the pool "
    "(tests/bench/test_vgn_clutter.py runs a short round drawn from the scans)",
    "egrasp bench --grid vgn_pile_ycb_floating_tared --methods adaptive --trials 50 --workers 1 "
    "--db vgn.sqlite": "as the line above, piled (a pile round costs about 30 CPU s)",
    "egrasp report vgn.sqlite --out report/vgn/": "it reports the database of the lines above "
    "(tests/bench/test_vgn_clutter.py checks the report of a short round)",
    "egrasp bench --grid paper_table3 --methods adaptive,paper,antipodal,pointnet --workers 1 "
    "--db table3.sqlite": "even one clearing run of 20 targets takes minutes "
    "(tests/bench/test_table3.py runs a 3-target clearing grid through the same command)",
    "egrasp bench --grid paper_table3_ycb --methods adaptive --workers 1 --db table3.sqlite": (
        "as paper_table3's, on sim/table3_ycb.yaml (tests/models/test_ycb.py and "
        "tests/models/test_objects.py check the scans' models)"
    ),
    "egrasp report table3.sqlite --out report/table3/": "it reports the database of the line "
    "above (tests/bench/test_table3.py checks the Table 3 report)",
    "python benchmarks/clearing_pictures.py table3.sqlite adaptive/front/table/5mm/0 --out "
    "out/t3pics --failures": "it re-runs a clearing run of the database above "
    "(tests/bench/test_table3.py runs the script on the 3-target grid)",
    "egrasp bench --grid paper_table1 --methods adaptive,paper,antipodal,pointnet --ray auto --db "
    "table1.sqlite": "it starts a local Ray (tens of seconds)",
}


@dataclass(frozen=True)
class Example:
    lang: str  # bash, python or yaml
    code: str  # a bash line (without its comment), or a whole block
    comment: str  # a bash line's trailing comment
    line: int  # where it starts in README.md

    @property
    def id(self) -> str:
        return f"L{self.line}-{self.lang}"


def readme_examples(text: str | None = None) -> list[Example]:
    """The README's fenced examples in order (one per bash line, one per python/yaml block)."""
    text = README.read_text() if text is None else text
    examples = []
    for m in re.finditer(r"^```(\w+)\n(.*?)^```", text, flags=re.S | re.M):
        lang, body = m.group(1), m.group(2)
        first = text.count("\n", 0, m.start()) + 2
        if lang != "bash":
            examples.append(Example(lang, body, "", first))
            continue
        for i, raw in enumerate(body.splitlines()):
            code, _, comment = raw.partition("  #")
            if code.strip() and not code.lstrip().startswith("#"):
                examples.append(Example(lang, code.strip(), comment.strip(), first + i))
    return examples


EXAMPLES = readme_examples()


def _param(e: Example):
    marks = [pytest.mark.slow] if e.code in SLOW else []
    return pytest.param(e, id=e.id, marks=marks)


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A folder standing in for a fresh clone's root: the repository's sim/ and benchmarks/ in
    it."""
    root = tmp_path_factory.mktemp("clone")
    for linked in LINKED:
        (root / linked).symlink_to(REPO / linked)
    return root


#: the python blocks share one namespace, as in one session
SCOPE: dict = {}


#: the repository's folders a clone has that the examples read (linked, not copied)
LINKED = ("sim", "benchmarks")


def _files(root: Path) -> set[str]:
    return {
        str(p.relative_to(root))
        for p in root.rglob("*")
        if p.is_file() and not any(p.is_relative_to(root / linked) for linked in LINKED)
    }


def _unignored(paths: set[str]) -> list[str]:
    """The paths (relative to a clone's root) that the repository's .gitignore does not ignore."""
    if not paths or shutil.which("git") is None or not (REPO / ".git").exists():
        return []
    done = subprocess.run(
        ["git", "check-ignore", "--no-index", "--stdin"],
        cwd=REPO,
        input="\n".join(sorted(paths)),
        capture_output=True,
        text=True,
    )
    return sorted(paths - set(done.stdout.split()))


def _shell(command: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
        "OMP_NUM_THREADS": "2",
    }
    return subprocess.run(
        ["bash", "-c", command],
        cwd=cwd,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _command(e: Example, clone: Path) -> tuple[str, Path]:
    """What runs for a README line, and where."""
    if e.code == "make demo":
        # the install step is checked by test_make_demo_installs_only_the_main_job; here the
        # Makefile's demo recipe runs without re-installing, writing into the clone
        venv = BIN.parent  # the environment running these tests
        stamps = " ".join(f"-o {venv}/{s}" for s in (".created", ".installed-main"))
        return f"make -s {stamps} demo VENV={venv} DEMO_OUT={clone / 'demo_out'}", REPO
    extra = SHORTENED.get(e.code, ([], ""))[0]
    return " ".join([e.code, *extra]), clone


@pytest.mark.parametrize("example", [_param(e) for e in EXAMPLES])
def test_readme_example_runs(example: Example, clone, monkeypatch):
    if example.code in NOT_RUN:
        pytest.skip(f"README line {example.line} not run: {NOT_RUN[example.code]}")
    before = _files(clone)
    if example.lang == "python":
        monkeypatch.chdir(clone)
        exec(compile(example.code, f"README.md:{example.line}", "exec"), SCOPE)
        _check_python(example, clone)
    elif example.lang == "yaml":
        name = re.match(r"# file: (\S+)", example.code)
        assert name, f"README line {example.line}: a yaml example starts with '# file: NAME'"
        (clone / name.group(1)).write_text(example.code)
        assert isinstance(yaml.safe_load(example.code), dict)
    else:
        command, cwd = _command(example, clone)
        done = _shell(command, cwd)
        status = re.search(r"exit (\d+)", example.comment)
        expected = int(status.group(1)) if status else 0
        printed = done.stdout + done.stderr
        assert done.returncode == expected, f"{command}\n{printed[-3000:]}"
        assert "Traceback" not in printed, printed[-3000:]
        if command.split()[:2] == ["egrasp", "demo"] or command.startswith("make"):
            # headless runs say nothing of Meshcat; --meshcat prints where it serves
            served = "--meshcat" in command
            assert ("meshcat: http://localhost:" in done.stdout) == served, printed[-2000:]
            assert served or "Meshcat" not in printed, printed[-2000:]
    created = _files(clone) - before
    assert not _unignored(created), (
        f"README line {example.line} leaves files git would track: {_unignored(created)}"
    )


def _check_python(example: Example, clone: Path) -> None:
    """What the README's python blocks promise beyond running."""
    if (
        "fit_ellipsoid(target)" in example.code
    ):  # the ten lines: a top-down grasp within 60 degrees of -z
        grasp = SCOPE["grasp"]
        assert np.degrees(np.arccos(-grasp.approach[2])) <= 60 + 1e-6
        assert SCOPE["row"].shape == (17,)
    if "my_object.ply" in example.code:  # clouds the CLI then reads, in metres
        from egrasp_drake.apps.cli import load_cloud

        for name in ("my_object.ply", "scene.pcd"):
            pts = load_cloud(clone / name)
            assert len(pts) >= 3000 and np.ptp(pts, axis=0).max() < 1.5
    if "GripperSpec.custom" in example.code:
        assert SCOPE["grasp"].gripper == SCOPE["my_gripper"]
        assert 0 < SCOPE["grasp"].width <= SCOPE["my_gripper"].max_opening


def test_the_lists_of_exceptions_name_readme_lines():
    lines = {e.code for e in EXAMPLES}
    for name, table in (("NOT_RUN", NOT_RUN), ("SHORTENED", SHORTENED), ("SLOW", SLOW)):
        stale = sorted(set(table) - lines)
        assert not stale, f"{name} names lines the README no longer has: {stale}"
    assert all(reason for reason in NOT_RUN.values()) and all(why for _, why in SHORTENED.values())


def test_readme_examples_are_found():
    # the parser sees every fenced block: bash lines one by one, python and yaml blocks whole
    text = "x\n```bash\na  # exit 1\n# only a comment\n\nb\n```\n```python\nc = 1\n```\n"
    found = readme_examples(text)
    assert [(e.lang, e.code, e.comment, e.line) for e in found] == [
        ("bash", "a", "exit 1", 3),
        ("bash", "b", "", 6),
        ("python", "c = 1\n", "", 9),
    ]
    assert {e.lang for e in EXAMPLES} == {"bash", "python", "yaml"} and len(EXAMPLES) > 20


@pytest.mark.skipif(
    shutil.which("git") is None or not (REPO / ".git").exists(), reason="not a git checkout"
)
def test_gitignore_covers_what_benchmarks_and_examples_leave():
    # what egrasp bench and report leave beside a database, and the README's own files
    left = {
        "quick.sqlite",
        "quick.sqlite-wal",
        "quick.sqlite-shm",
        "t1.sqlite.pending.jsonl",
        "quick_report/report.md",
        "report/tgsr.csv",
        "demo_out/frame.npz",
        "out/box3/grasp.png",
        "my_object.ply",
        "scene.pcd",
        "my_gripper.yaml",
    }
    assert _unignored(left | {"stray.txt"}) == ["stray.txt"]


# -- the set-up ---------------------------------------------------------------------------
def _make_dry_run(tmp_path: Path, target: str) -> list[str]:
    """The commands `make TARGET` would run in a fresh clone (no .venv yet)."""
    for rel in ("Makefile", "pyproject.toml", "scripts/check_system_deps.sh"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, tmp_path / rel)
    done = subprocess.run(["make", "-n", target], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return [
        ln for ln in done.stdout.splitlines() if "pip install" in ln and "--upgrade pip" not in ln
    ]


def test_make_demo_installs_only_the_main_job(tmp_path):
    installs = _make_dry_run(tmp_path, "demo")
    assert installs == [".venv/bin/python -m pip install -q -e ."], installs


def test_make_test_installs_the_test_extras(tmp_path):
    installs = _make_dry_run(tmp_path, "test")
    assert installs == ['.venv/bin/python -m pip install -q -e ".[dev,learning]"'], installs
    extras = __import__("tomllib").loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert extras["learning"] == ["torch==2.13.0"] and any(
        d.startswith("ray") for d in extras["dev"]
    )


def test_the_setup_is_two_commands():
    block = README.read_text().split("## Set-up", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    assert [ln.split("#")[0].strip() for ln in block.splitlines()] == ["make demo", "make test"]


def test_ci_runs_the_readme_test_command():
    readme = README.read_text()
    ci = (REPO / ".ci" / "run").read_text()
    assert "make test" in readme and "make test" in ci
