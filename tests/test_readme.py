"""The README's promises: its Python example runs, and CI runs its test command."""

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def test_readme_python_example_runs():
    text = (REPO / "README.md").read_text()
    code = text.split("```python", 1)[1].split("```", 1)[0]
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    grasp = scope["grasp"]
    # the example asks for a top-down grasp within 60 degrees of -z
    assert np.degrees(np.arccos(-grasp.approach[2])) <= 60 + 1e-6
    assert scope["row"].shape == (17,)


def test_ci_runs_the_readme_test_command():
    readme = (REPO / "README.md").read_text()
    ci = (REPO / ".ci" / "run").read_text()
    assert "make test" in readme and "make test" in ci
