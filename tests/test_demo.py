"""`plnet demo` with a tiny budget: the whole pipeline runs, writes its table, JSON and figures."""

import json
import math

import pytest

from plnet_plugin import cli
from plnet_plugin.experiments import demo

TINY = ["--steps", "1", "--height", "64", "--width", "96", "--batch-size", "2", "--train-scenes", "1",
        "--train-frames", "13", "--test-scenes", "1", "--test-frames", "2", "--device", "cpu", "--no-progress"]
#: the demo with both methods trained from scratch, PLNet on the paper's planar head
FROM_SCRATCH = ["--start-steps", "none", "--planar-param", "coefficients"]


def _results(abs_rel_base, abs_rel_plnet):
    structure = {"avg_dev": 0.1, "ratio": 0.02}
    return {name: {"depth": {"abs_rel": value, "rmse": 1.0, "a1": 0.5},
                   "flatness": {"pseudo": structure, "exact": structure},
                   "straightness": {"pseudo": structure, "exact": structure}}
            for name, value in (("baseline", abs_rel_base), ("PLNet", abs_rel_plnet))}


def test_table_marks_the_direction_of_each_change():
    table = demo.demo_table(_results(0.20, 0.15))
    assert "| depth | AbsRel | 0.2000 | 0.1500 | -25.0% (better) |" in table
    assert "| depth | δ<1.25 | 0.5000 | 0.5000 | +0.0% |" in table
    assert "(worse)" in demo.demo_table(_results(0.20, 0.30))
    assert len(table.splitlines()) == 2 + 3 + 8  # header, rule, depth rows, 2 sources x 4 structure rows
    with_reference = _results(0.20, 0.15)
    with_reference[demo.REFERENCE] = _results(0.25, 0.25)["baseline"]
    table = demo.demo_table(with_reference)
    assert "| depth | AbsRel | 0.2000 | 0.1500 | -25.0% (better) | 0.2500 |" in table


@pytest.mark.slow
def test_demo_end_to_end_and_reuses_finished_runs(tmp_path, capfd):
    """Both methods from scratch (--start-steps none, PLNet's planar head of coefficients)."""
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out), *FROM_SCRATCH, *TINY]) == 0
    printed = capfd.readouterr().out
    assert "| depth | AbsRel |" in printed and "flatness (exact)" in printed
    report = json.loads((out / "demo.json").read_text())
    assert set(report["results"]) == {"baseline", "PLNet", demo.REFERENCE}
    assert report["results"][demo.REFERENCE]["flatness"]["exact"]["avg_dev"] < 1e-6  # constant depth is flat
    for name, result in report["results"].items():
        assert result["num_images"] == 2, name
        assert math.isfinite(result["depth"]["abs_rel"]), name
        assert set(result["flatness"]) == {"pseudo", "exact"}, name
    for figure in report["figures"]:
        assert (out / "figures").samefile(type(out)(figure).parent) and type(out)(figure).stat().st_size > 1000
    weights = {method: out / "runs" / method / "model.pt" for method in ("baseline", "plnet")}
    assert not list((out / "runs").rglob("checkpoints"))
    assert sorted(p.name for p in out.rglob("*.pt")) == ["model.pt", "model.pt"]  # no optimiser state, no step_*.pt
    assert f"{weights['plnet']}" in printed and "MB" in printed  # it says where it wrote what
    stored = {m: json.loads((out / "runs" / m / "done.json").read_text()) for m in weights}
    assert (stored["plnet"]["planar_bounds"], stored["plnet"]["planar_init_depth"]) == (True, 3.0)
    assert all((c["min_depth"], c["max_depth"]) == (0.5, 20.0) for c in stored.values())  # one depth range
    assert stored["baseline"]["planar_init_depth"] is None and report["budget"]["planar_bounds"] is True
    before = {method: path.stat().st_mtime_ns for method, path in weights.items()}
    assert cli.main(["demo", "--out", str(out), *FROM_SCRATCH, *TINY[:-1]]) == 0  # progress bars on this time
    assert {m: p.stat().st_mtime_ns for m, p in weights.items()} == before  # same config: reused, not retrained
    assert capfd.readouterr().err.count("finished run of the same config, reused") == 2
    assert cli.main(["demo", "--out", str(out), *FROM_SCRATCH, *TINY, "--lr", "2e-4"]) == 0
    assert all(p.stat().st_mtime_ns != before[m] for m, p in weights.items())  # another config: retrained
    assert "other settings (lr); training afresh" in capfd.readouterr().err


def test_fine_tuning_demo_starts_both_methods_from_the_baseline_it_trained(tmp_path, capfd):
    """--start-steps: a baseline trains first; both columns continue from its weights, PLNet on the
    disparity-parameterised planar head, whose first prediction is the start's depth."""
    import torch

    from plnet_plugin.baseline.checkpoint import load_depth_model
    from plnet_plugin.baseline.config import TrainConfig
    from plnet_plugin.baseline.initialisation import initialise
    from plnet_plugin.baseline.model import build_sfm_model
    from plnet_plugin.baseline.plugins import make_plugin_manager
    from plnet_plugin.experiments.budget import DemoBudget

    with pytest.raises(ValueError, match="planar_param='disparity'"):
        DemoBudget(start_steps=10, planar_param="coefficients")
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out), *TINY, "--start-steps", "1", "--planar-param", "disparity"]) == 0
    assert "a baseline trained 1 steps from scratch, then 1 more steps" in capfd.readouterr().out
    stored = {m: json.loads((out / "runs" / m / "done.json").read_text()) for m in ("start", "baseline", "plnet")}
    start = out / "runs" / "start" / "model.pt"
    assert stored["baseline"]["init"] == stored["plnet"]["init"] == str(start) and stored["start"]["init"] is None
    assert stored["plnet"]["planar_param"] == "disparity" and stored["start"]["head"] == "disparity"
    trained, _ = load_depth_model(start)
    config = TrainConfig.from_dict(stored["plnet"]).resolve()
    planar = build_sfm_model(config, make_plugin_manager([], True))
    initialise(planar, config)
    image, K = torch.rand(1, 3, 64, 96), torch.tensor([[[60.0, 0, 47.5], [0, 60.0, 31.5], [0, 0, 1]]])
    with torch.no_grad():
        torch.testing.assert_close(planar.depth.eval()(image, K)[0]["depth"], trained(image, K)[0]["depth"],
                                   rtol=1e-5, atol=1e-6)
