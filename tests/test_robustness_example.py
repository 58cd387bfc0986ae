"""The supplementary robustness experiment (examples/robustness_analysis.py) with fewer sets."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "robustness_analysis.py"


@pytest.fixture(scope="module")
def robustness():
    spec = importlib.util.spec_from_file_location("robustness_analysis", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_plane_consistency_is_linear_in_the_outlier_and_ssp_is_not(robustness):
    results = robustness.run(num_sets=100_000, steps=20)
    for name, rows in results["positions"].items():
        d_pc = [r["dL_pc"] for r in rows[1:]]
        d_ssp = [r["dL_ssp"] for r in rows[1:]]
        mean = sum(d_pc) / len(d_pc)
        assert 5e-4 < mean < 1e-3, name  # ~7e-4 per 0.1 m step
        assert all(abs(d - mean) < 0.02 * mean for d in d_pc), name  # constant increments
        assert all(b > a for a, b in zip(d_ssp[1:], d_ssp[2:])), name  # growing increments
        assert d_ssp[-1] > 1.2 * d_ssp[0], name
        assert rows[0]["L_pc"] == pytest.approx(0.0, abs=1e-12)


def test_cli_writes_json(robustness, tmp_path):
    assert robustness.main(["--out", str(tmp_path), "--num-sets", "2000"]) == 0
    assert (tmp_path / "robustness.json").is_file()
