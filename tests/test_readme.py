"""The README's example reads a real run, and the commands it documents exist."""
from __future__ import annotations

import re
import subprocess
import sys

from conftest import REPO

README = (REPO / "README.md").read_text()


def _example() -> str:
    blocks = re.findall(r"^```python readme-example\n(.*?)^```", README, re.S | re.M)
    assert len(blocks) == 1, "README.md needs exactly one ```python readme-example block"
    return blocks[0]


def test_readme_example_runs(small_run, tmp_path):
    code = _example()
    run = re.search(r'run = "([^"]+)"', code).group(1)
    cwd = tmp_path / "cwd"
    (cwd / run).parent.mkdir(parents=True)
    (cwd / run).symlink_to(small_run, target_is_directory=True)  # small_run is case3/it2-iait2f
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "ok" in proc.stdout or "diverged" in proc.stdout
    assert "IAE_1" in proc.stdout and len(proc.stdout.strip().splitlines()) >= 4  # status line, header, 2 rows


def test_readme_table_lists_every_group_and_option():
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `([a-z_]+)` \| (.*) \|$", README, re.M)}
    for group in sorted(p for p in (REPO / "conf").iterdir() if p.is_dir() and p.name != "hydra"):
        assert group.name in rows, f"README's group table misses {group.name}"
        for option in sorted(group.glob("*.yaml")):
            assert f"`{option.stem}`" in rows[group.name], f"README's group table misses {group.name}={option.stem}"


def test_readme_documents_the_commands():
    for text in ("make reproduce", "make test", "it2exp-run experiment=case3 approximator=type1 controller=baseline seeds=8",
                 "hydra/launcher=joblib", "hydra/launcher=submitit_local", "hydra/launcher=submitit_slurm"):
        assert text in README, text
    makefile = (REPO / "Makefile").read_text()
    for target in ("install:", "test:", "reproduce:", "bench:", "sweep:"):
        assert re.search(rf"^{target}", makefile, re.M), target


def test_readme_api_example_runs(tmp_path):
    blocks = re.findall(r"^```python readme-api\n(.*?)^```", README, re.S | re.M)
    assert len(blocks) == 1, "README.md needs exactly one ```python readme-api block"
    proc = subprocess.run([sys.executable, "-c", blocks[0]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].split() == ["seed", "status", "IAE_1", "IAE_2"] and len(lines) >= 3 + 5  # 2 runs, then 3 times
    assert "q1" in proc.stdout and "q2" in proc.stdout
