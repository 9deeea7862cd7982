"""The README's Python example runs as written, and its set-up commands are the ones CI uses."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks, "README has no python example"
    namespace = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    fix = namespace["fix"]
    assert fix.ok
    assert np.hypot(fix.x - 1.2, fix.y - 0.4) < 0.005
    assert np.allclose(namespace["omniloc"].trilaterate([[0, 0], [4, 0], [0, 3]], [2.5, 2.5, 2.5]), [2.0, 1.5])


def test_ci_runs_the_readme_test_command():
    command = 'pip install -e ".[test]" && python -m pytest -q -n auto'
    assert command in README
    assert command in (ROOT / ".ci" / "run").read_text()
    assert "pip install . && omniloc simulate --target 3,1,-11.6" in README
