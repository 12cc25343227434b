"""The paper's reproduction command: its JSON, table and figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from astsmc_eval.io import read_block
from astsmc_eval.paper_results import PAPER_RMS_DEG
from astsmc_eval.reproduce import (
    CONTROLLERS,
    MARKDOWN_END,
    MARKDOWN_PAGE,
    MARKDOWN_START,
    format_table,
    markdown_block,
    reproduce,
)

# the end-to-end reproduction (both paper scenarios, three controllers, figures)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    return out, reproduce(out)


def test_json_has_exactly_the_documented_shape(result):
    out, res = result
    data = json.loads((out / "reproduction.json").read_text())
    assert data == res
    assert set(data) == {"nominal", "perturbed", "paper", "settings"}
    for case in ("nominal", "perturbed"):
        assert set(data[case]) == set(CONTROLLERS) == {"STSMC", "ASTSMC", "ASTSMC-equal-slope"}
        for rms in data[case].values():
            assert len(rms) == 3 and all(np.isfinite(rms)) and all(r > 0 for r in rms)
    assert data["paper"] == PAPER_RMS_DEG
    assert data["settings"] == {"dt": 0.001, "duration": 10.0, "u_max": 10.0, "step_deg": 10.0}


def test_our_numbers_come_from_the_metric_not_the_paper(result):
    _, res = result
    assert res["nominal"]["STSMC"] != res["paper"]["nominal"]["STSMC"]
    # the equal-slope ablation sits between the two: part of the gain is the steeper surface
    nom = res["nominal"]
    assert all(a < e < s for a, e, s in zip(nom["ASTSMC"], nom["ASTSMC-equal-slope"], nom["STSMC"], strict=True))


def test_figures_are_written(result):
    out, _ = result
    for name in ("tracking_nominal", "tracking_perturbed", "control_nominal", "control_perturbed", "bhat_perturbed"):
        png = out / f"{name}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*"))  # no temporary files left behind


def test_table_prints_ours_beside_the_paper(result):
    _, res = result
    table = format_table(res)
    assert "Table 2" in table and "Table 3" in table
    assert (
        f"{res['perturbed']['ASTSMC'][0]:9.4f}" in table and f"{PAPER_RMS_DEG['perturbed']['ASTSMC'][0]:9.4f}" in table
    )


def test_command_line_runs(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "astsmc_eval.reproduce", "--out", str(tmp_path), "--no-figures"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    assert "Table 2" in res.stdout and (tmp_path / "reproduction.json").exists()


def test_reproduction_page_shows_what_the_code_computes(result):
    _, res = result
    page = Path(__file__).resolve().parents[1] / MARKDOWN_PAGE
    assert read_block(page, MARKDOWN_START, MARKDOWN_END) == markdown_block(res)
