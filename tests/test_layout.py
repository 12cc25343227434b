"""The installed import names and the layering: what a user's own files and other packages
cannot collide with, and the one CLI contract of every command.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from astsmc_eval.analysis.cli import TOOLS
from astsmc_eval.analysis.cli import main as analysis_main

COMMANDS = [
    ("astsmc_eval.leaderboard", "astsmc-leaderboard"),
    ("astsmc_eval.reproduce", "astsmc-reproduce"),
    ("astsmc_train", "astsmc-train"),
    ("astsmc_eval.analysis.cli", "astsmc-analysis"),
    ("astsmc_train.tune", "astsmc-tune"),
]


def python(code_or_args: list[str], cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *code_or_args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_the_project_installs_no_generic_top_level_names(tmp_path):
    """Outside the repository, ``baselines``, ``train`` and ``eval`` are not importable from
    this project: they cannot shadow another package's ``baselines`` or a user's files.
    """
    code = "import importlib.util as u; print([u.find_spec(n) is None for n in ('baselines', 'train', 'eval')])"
    res = python(["-c", code], tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[True, True, True]"


@pytest.mark.parametrize(("module", "prog"), COMMANDS)
def test_a_users_own_train_eval_and_baselines_files_do_not_shadow_the_commands(module, prog, tmp_path):
    for name in ("train", "eval", "baselines"):
        (tmp_path / f"{name}.py").write_text("raise SystemExit('the user file ran')\n")
    res = python(["-m", module, "--help"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "the user file ran" not in res.stdout + res.stderr
    assert prog in res.stdout


@pytest.mark.parametrize(("module", "prog"), COMMANDS)
def test_every_command_gives_one_line_and_status_2_for_an_unknown_option(module, prog, tmp_path):
    # else argparse names a missing required argument first
    required = {"astsmc-train": ["--out", "x"], "astsmc-tune": ["pid"]}.get(prog, [])
    res = python(["-m", module, *required, "--no-such-option"], tmp_path)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(err) == 1, res.stderr
    assert err[0].startswith(prog) and "--no-such-option" in err[0]


@pytest.mark.parametrize("tool", list(TOOLS))
def test_every_analysis_tool_has_help_and_the_contract(tool, capsys):
    assert analysis_main([tool, "--help"]) == 0
    assert f"astsmc-analysis {tool}" in capsys.readouterr().out
    assert analysis_main([tool, "x", "--bogus"]) == 2  # after a positional, for the tools that need one
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bogus" in err[0]


def test_an_unknown_analysis_tool_is_named(capsys):
    assert analysis_main(["nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert "'nope'" in err and "paired" in err and len(err.splitlines()) == 1
