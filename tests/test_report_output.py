"""What the report writes and refuses (issue 27, items 1, 7, 8, 15, 16).

Each test runs `it2exp-report ...` (cli.main) and states the exit code, the one line on
stderr and what is left on disk. The traces are the synthetic ones of test_report.py
(constant error and control, so every page has closed-form numbers).
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import pytest

from it2exp.report import cli
from it2exp.report import output as output_mod
from it2exp.report.output import MANIFEST, STAGE, Output

from test_report import synthetic_sweep, write_traces


@pytest.fixture()
def sweep(tmp_path):
    synthetic_sweep(tmp_path / "runs")
    return tmp_path / "runs"


def _report(sweep, out, *extra):
    return cli.main([str(sweep), "--out", str(out), "--no-figures", *extra])


def _snapshot(directory: Path) -> dict:
    return {p.relative_to(directory).as_posix(): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def _one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# --------------------------------------------------------------------------- 27.1: foreign files
FOREIGN_DIR = [  # every subcommand that fills an --out directory
    ["reproduce", "{runs}", "--no-figures"],
    ["montecarlo", "{runs}", "--no-figures"],
    ["comparators", "{runs}", "--no-figures"],
    ["ablation", "delta", "--dir", "{runs}", "--no-figures"],
    ["ablation", "--all", "--root", "{runs}", "--no-figures"],
    ["sweep", "{runs}", "--no-figures"],  # (not in the issue)
    ["plot", "{runs}/dir01"],  # (not in the issue)
]


@pytest.mark.parametrize("command", FOREIGN_DIR, ids=lambda c: " ".join(c[:2]))
def test_every_directory_page_refuses_a_directory_of_files_it_did_not_write(sweep, tmp_path, capsys, command):
    """`it2exp-report <cmd> ... --out DIR` with DIR holding the user's notes.md: exit 2, one
    line naming the file, DIR exactly as it was."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.md").write_text("my notes\n")
    (out / "summary.csv").write_text("mine,too\n")
    before = _snapshot(out)
    args = [a.format(runs=sweep) for a in command] + ["--out", str(out)]
    assert cli.main(args) == 2
    assert "holds files the report did not write (notes.md, summary.csv)" in _one_error(capsys)
    assert _snapshot(out) == before and sorted(p.name for p in out.iterdir()) == ["notes.md", "summary.csv"]


@pytest.mark.parametrize("command", FOREIGN_DIR, ids=lambda c: " ".join(c[:2]))
def test_every_directory_page_refuses_an_out_that_is_the_users_file(sweep, tmp_path, capsys, command):
    """(not in the issue) `it2exp-report <cmd> ... --out FILE`, FILE the user's own file (a
    page that writes a directory): exit 2, one line, FILE unchanged, nothing else made."""
    target = tmp_path / "notes.md"
    target.write_text("my notes\n")
    args = [a.format(runs=sweep) for a in command] + ["--out", str(target)]
    assert cli.main(args) == 2
    assert f"--out {target}: exists and is not a directory" in _one_error(capsys)
    assert target.read_text() == "my notes\n" and sorted(p.name for p in tmp_path.iterdir()) == ["notes.md", "runs"]


@pytest.mark.parametrize("command", [["theory", "--paper-cases"], ["calibration", "{runs}"]], ids=lambda c: c[0])
def test_a_file_page_refuses_a_symlink_to_the_users_file(sweep, tmp_path, capsys, command):
    """(not in the issue) `--out PAGE.md` where PAGE.md is a symlink to the user's file: exit
    2, the user's file and the link unchanged."""
    mine = tmp_path / "mine.md"
    mine.write_text("the user's own page\n")
    link = tmp_path / "PAGE.md"
    link.symlink_to(mine)
    assert cli.main([a.format(runs=sweep) for a in command] + ["--out", str(link)]) == 2
    assert f"--out {link}: a file the report did not write" in _one_error(capsys)
    assert mine.read_text() == "the user's own page\n" and link.is_symlink()


@pytest.mark.parametrize("command", [["theory", "--paper-cases"], ["calibration", "{runs}"]], ids=lambda c: c[0])
def test_every_file_page_refuses_an_out_file_it_did_not_write(sweep, tmp_path, capsys, command):
    """`it2exp-report theory|calibration --out FILE` on the user's FILE: exit 2, FILE unchanged."""
    target = tmp_path / "THEORY.md"
    target.write_text("the user's own page\n")
    assert cli.main([a.format(runs=sweep) for a in command] + ["--out", str(target)]) == 2
    assert f"--out {target}: a file the report did not write" in _one_error(capsys)
    assert target.read_text() == "the user's own page\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["THEORY.md", "runs"]


def test_a_file_named_like_a_page_in_a_report_directory_is_refused(sweep, tmp_path, capsys):
    """A directory the report wrote, in which the user then put a file the next report
    would write (table1.md not in the manifest): exit 2, the user's file kept."""
    out = tmp_path / "r"
    assert _report(sweep, out) == 0
    names = set((out / MANIFEST).read_text().split())
    (out / MANIFEST).write_text("".join(f"{n}\n" for n in sorted(names - {"table1.md"})))
    (out / "table1.md").write_text("mine\n")
    assert _report(sweep, out) == 2
    assert "holds table1.md, which the report did not write" in _one_error(capsys)
    assert (out / "table1.md").read_text() == "mine\n"


def test_bad_input_leaves_no_output_directory(tmp_path, capsys):
    """A missing input into a new --out a/b/c: exit 2, no directory made."""
    out = tmp_path / "a" / "b" / "c"
    assert cli.main([str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "does not exist" in _one_error(capsys)
    assert not (tmp_path / "a").exists()


# --------------------------------------------------------------------------- 27.1: atomic, rerun
def test_a_report_killed_before_its_commit_point_leaves_the_old_page_and_the_rerun_accepts_it(sweep, tmp_path):
    """A kill while the new files are staged leaves the old files and a staging directory
    (no commit mark), exactly what a SIGKILL leaves; the rerun drops the staging and writes."""
    out = tmp_path / "r"
    assert _report(sweep, out) == 0
    old = _snapshot(out)
    stage = out / STAGE
    stage.mkdir()
    (stage / "table1.md").write_text("half a new page")  # no .complete: not committed
    assert {k: v for k, v in _snapshot(out).items() if not k.startswith(STAGE)} == old
    assert _report(sweep, out) == 0
    assert _snapshot(out) == old and not stage.exists()


def test_a_report_killed_after_its_commit_point_is_finished_by_the_next_one(sweep, tmp_path, monkeypatch):
    """A kill while the committed files are moved into place (here: the third move fails)
    leaves a mix on disk; the next report into the directory moves the rest first, then
    writes, and the page is whole."""
    out = tmp_path / "r"
    assert _report(sweep, out) == 0
    whole = _snapshot(out)
    moves = []

    def dying_replace(src, dst):
        moves.append(dst)
        if len(moves) == 3:
            raise KeyboardInterrupt  # what SIGINT does; SIGKILL leaves the same files
        os.rename(src, dst)
    monkeypatch.setattr(output_mod.os, "replace", dying_replace)
    with pytest.raises(KeyboardInterrupt):
        _report(sweep, out)
    monkeypatch.undo()
    assert (out / STAGE / ".complete").is_file()
    output_mod.recover(out)
    assert _snapshot(out) == whole  # the same inputs: the finished page equals the first


def test_a_full_disk_keeps_the_old_page_and_the_rerun_writes(sweep, tmp_path, monkeypatch, capsys):
    """ENOSPC while staging: exit 2 with the OS's words, the old files byte for byte, no
    staging left; the rerun (space freed) is accepted."""
    out = tmp_path / "r"
    assert _report(sweep, out) == 0
    old = _snapshot(out)
    real = Path.write_bytes

    def full(self, data):
        if STAGE in self.parts and self.name == "table1.csv":
            raise OSError(28, "No space left on device", str(self))
        return real(self, data)
    monkeypatch.setattr(Path, "write_bytes", full)
    assert _report(sweep, out) == 2
    assert "No space left on device" in _one_error(capsys)
    monkeypatch.undo()
    assert _snapshot(out) == old and not (out / STAGE).exists()
    assert _report(sweep, out) == 0


def test_two_reports_into_one_directory_do_not_both_succeed(sweep, tmp_path, capsys):
    """While one report holds --out (its lock), a second one exits 2 and writes nothing."""
    out = tmp_path / "r"
    with Output(dirs=[out]):
        assert _report(sweep, out) == 2
        assert "another it2exp-report is writing into it" in _one_error(capsys)
        assert list(out.iterdir()) == []
    assert _report(sweep, out) == 0  # the lock ends with its holder


# --------------------------------------------------------------------------- 27.16: modes
@pytest.mark.slow  # three whole reproduce pages with their figures, ~10 s each
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_files_get_the_users_umask(sweep, tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        assert cli.main([str(sweep), "--out", str(tmp_path / "r")]) == 0
        assert cli.main(["theory", "--paper-cases", "--out", str(tmp_path / "r" / "THEORY.md")]) == 0
    finally:
        os.umask(old)
    files = [p for p in (tmp_path / "r").iterdir() if p.is_file()]
    assert len(files) > 20 and {p.name for p in files} >= {"THEORY.md", "table1.md", "fig06_case1_outputs.png"}
    assert {oct(p.stat().st_mode & 0o777) for p in files} == {oct(mode)}


# --------------------------------------------------------------------------- 27.7, 27.8, 27.15
@pytest.mark.parametrize("actual,named,command", [
    ("case3", "case1", []),
    ("case1", "case2", []),  # (not in the issue) a case-1 run named case 2, on the paper's pages
    ("case2", "case3", ["montecarlo"]),  # (not in the issue) on the Monte Carlo page
    ("case3", "case2", ["comparators"]),  # (not in the issue) on the comparators page
], ids=["case3-as-case1", "case1-as-case2", "montecarlo", "comparators"])
def test_a_name_that_contradicts_the_config_is_refused(tmp_path, capsys, actual, named, command):
    """`name=<named>` on a run with the delay and hysteresis of <actual>, the config rehashed so
    that only the name differs (name is outside the config hash, as a rerun with another
    name= leaves it): exit 2, one line, no output."""
    path = write_traces(tmp_path / "runs/x/traces.h5", name=actual, approximator="it2", controller="iait2f",
                        e=[0.1, 0.1], u=[1.0, 1.0])
    with h5py.File(path, "a") as f:
        f.attrs["config"] = f.attrs["config"].replace(f"name: {actual}", f"name: {named}")
    assert cli.main([*command, str(tmp_path / "runs"), "--out", str(tmp_path / "r"), "--no-figures"]) == 2
    line = _one_error(capsys)
    assert f"name: {named} says case {named[-1]}" in line and f"is {actual}" in line, line
    assert not (tmp_path / "r").exists()


def test_a_cell_of_two_code_versions_is_refused(tmp_path, capsys):
    """Two seed batches of one cell whose code_fingerprints differ: exit 2, naming both files."""
    for k, fp in enumerate(("aaaa", "bbbb")):
        write_traces(tmp_path / f"runs/b{k}/traces.h5", name="case1", approximator="it2", controller="iait2f",
                     e=[0.1 * (k + 1)] * 2, u=[1.0, 1.0], seeds=(k,), fingerprint=fp)
    assert cli.main([str(tmp_path / "runs"), "--out", str(tmp_path / "r")]) == 2
    line = _one_error(capsys)
    assert "b0/traces.h5 and" in line and "b1/traces.h5" in line and "2 code versions" in line


def test_two_cells_of_two_code_versions_are_refused(tmp_path, capsys):
    """(27.8, not in the issue) Table 1's pair from two code versions, each cell of one version
    (type-2 by code aaaa, type-1 by code bbbb): `it2exp-report runs --out r` would set their
    IAE side by side; exit 2, one line naming a file of each, no r."""
    for cell, (approximator, controller, fp) in {"t2": ("it2", "iait2f", "aaaa"), "t1": ("type1", "baseline", "bbbb")}.items():
        write_traces(tmp_path / f"runs/{cell}/traces.h5", name="case1", approximator=approximator,
                     controller=controller, e=[0.1, 0.1], u=[1.0, 1.0], seeds=(0,), fingerprint=fp)
    assert cli.main([str(tmp_path / "runs"), "--out", str(tmp_path / "r")]) == 2
    line = _one_error(capsys)
    assert "t1/traces.h5 and" in line and "t2/traces.h5" in line and "2 code versions" in line, line
    assert not (tmp_path / "r").exists()


def test_an_input_of_symlinked_cells_is_read(tmp_path, capsys):
    """A directory whose cells are symlinks to run directories elsewhere (and a link back up,
    a loop): every cell is found once."""
    synthetic_sweep(tmp_path / "store")
    links = tmp_path / "links"
    links.mkdir()
    for d in sorted((tmp_path / "store").iterdir()):
        (links / d.name).symlink_to(d, target_is_directory=True)
    (links / "loop").symlink_to(links, target_is_directory=True)
    assert cli.main([str(links), "--out", str(tmp_path / "r"), "--no-figures"]) == 0
    assert "12 cells" in capsys.readouterr().out


def test_an_input_of_dangling_symlinks_says_so(tmp_path, capsys):
    """Cells linked to run directories that were moved away: exit 2, the line names them."""
    links = tmp_path / "links"
    links.mkdir()
    (links / "case1").symlink_to(tmp_path / "moved" / "case1", target_is_directory=True)
    assert cli.main([str(links), "--out", str(tmp_path / "r")]) == 2
    line = _one_error(capsys)
    assert f"no traces.h5 found under {links} (1 symlinks below point nowhere, e.g. {links / 'case1'})" in line
    assert not (tmp_path / "r").exists()


KILLED_MIDWAY = """
import os, sys
from it2exp.report import cli, output
real = os.replace
moved = []
def replace(src, dst):
    moved.append(dst)
    if len(moved) == 5:  # the commit mark, the manifest and two files moved: tell the test, wait for the kill
        with open(sys.argv[1], "w") as fifo:
            fifo.write("moving\\n")
        with open(sys.argv[2]) as never:
            never.read()
    real(src, dst)
output.os.replace = replace
sys.exit(cli.main(sys.argv[3:]))
"""


@pytest.mark.slow  # the report in a subprocess, killed
def test_kill_9_after_the_commit_point_then_a_rerun_gives_the_whole_new_page(sweep, tmp_path):
    """`kill -9` of a report while it moves its committed files (synchronised on a FIFO the
    report writes once it is there, no clock): the directory holds a mix and the committed
    staging; the next report finishes the move first, and the page is whole."""
    import signal
    import subprocess
    import sys

    out = tmp_path / "r"
    assert _report(sweep, out) == 0
    whole = _snapshot(out)
    for k in (0, 1, 2, 3):  # a different page: another sweep's numbers
        write_traces(tmp_path / f"other/c{k}/traces.h5", name="case1", approximator=("it2", "type1")[k % 2],
                     controller=("iait2f", "baseline")[k // 2], e=[0.3, 0.4], u=[7.0, 8.0])
    here, never = tmp_path / "here.fifo", tmp_path / "never.fifo"
    os.mkfifo(here)
    os.mkfifo(never)
    proc = subprocess.Popen([sys.executable, "-c", KILLED_MIDWAY, str(here), str(never),
                             str(tmp_path / "other"), "--out", str(out), "--no-figures"])
    with open(here) as fifo:
        assert fifo.readline() == "moving\n"
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    assert (out / STAGE / ".complete").is_file()
    mixed = _snapshot(out)
    placed = [k for k in whole if k != MANIFEST and mixed.get(k) != whole[k]]
    staged = [k for k in mixed if k.startswith(STAGE + "/") and not k.endswith(".complete")]
    assert len(placed) == 2 and staged  # two new files in place, the rest still staged
    assert _report(tmp_path / "other", out) == 0
    assert not (out / STAGE).exists()
    fresh = tmp_path / "fresh"
    assert _report(tmp_path / "other", fresh) == 0
    assert {k: v for k, v in _snapshot(out).items() if k != MANIFEST} == \
        {k: v for k, v in _snapshot(fresh).items() if k != MANIFEST}


# --------------------------------------------------------------------------- 27.13: a malformed config attribute
@pytest.mark.parametrize("config", ["{a: [", "\ttab: 1", "a: b: c"], ids=["unclosed", "tab", "mapping"])
@pytest.mark.parametrize("command", [["reproduce"], ["montecarlo"], ["comparators"], ["plot"]], ids=lambda c: c[0])
def test_a_malformed_config_attribute_is_one_line(tmp_path, capsys, command, config):
    """`it2exp-report <page> RUNS --out OUT` where one traces.h5's root `config` attribute was
    overwritten with text that is not YAML (it used to be a 30-line yaml.ParserError
    traceback): exit 2, one line naming the file and the attribute, no OUT made."""
    path = write_traces(tmp_path / "runs/c1/traces.h5", name="case1", approximator="it2", controller="iait2f",
                        e=[0.1, 0.1], u=[1.0, 1.0])
    with h5py.File(path, "a") as f:
        f.attrs["config"] = config
    source = path.parent if command == ["plot"] else tmp_path / "runs"
    out = tmp_path / "out"
    assert cli.main([*command, str(source), "--out", str(out)] + ([] if command == ["plot"] else ["--no-figures"])) == 2
    line = _one_error(capsys)
    assert f"error: {path}: the config attribute is not a readable config (" in line, line
    assert "the file is damaged or was edited" in line, line
    assert not out.exists()
