"""The Table 3 ablation runner (plnet ablate): row definitions, tables, and a one-step run."""

import dataclasses
import json
import math
from pathlib import Path

import pytest
import torch

from plnet_plugin import cli
from plnet_plugin.baseline.config import TrainConfig
from plnet_plugin.experiments import ablation, runs
from plnet_plugin.experiments.budget import AblationBudget, DemoBudget
from plnet_plugin.experiments.rows import METRICS, ROWS, ablation_table, relative_change

#: Table 3: row -> (head, smoothness, L_pc on, L_lc on)
TABLE3 = {
    "b": ("disparity", "disparity", False, False),
    "c": ("disparity", "disparity", True, False),
    "d": ("disparity", "disparity", True, True),
    "e": ("planar", "none", False, False),
    "f": ("planar", "planar", False, False),
    "h": ("planar", "planar", True, False),
    "j": ("planar", "planar", False, True),
    "l": ("planar", "planar", True, True),
}


def test_rows_are_table3_through_the_trainer_config(tmp_path):
    budget = AblationBudget(steps=7, seeds=(3,))
    plnet = TrainConfig(method="plnet").resolve()
    assert set(ROWS) == set(TABLE3)
    for row, (head, smoothness, pc, lc) in TABLE3.items():
        cfg = ablation.row_config(row, 3, budget, tmp_path, tmp_path / row, progress=False)
        assert (cfg.head, cfg.smoothness, cfg.w_pc > 0, cfg.w_lc > 0) == (head, smoothness, pc, lc), row
        assert cfg.photometric == "sum" and cfg.max_steps == 7 and cfg.seed == 3, row
        assert (cfg.height, cfg.width, cfg.batch_size, cfg.lr) == (96, 128, 4, 1e-4), row
        if pc:
            assert cfg.w_pc == plnet.w_pc == 2.0
        if lc:
            assert cfg.w_lc == plnet.w_lc == 0.5
        if smoothness == "disparity":
            assert cfg.w_smooth == 0.001  # L_ds, Tab. 3
        if smoothness == "planar":
            assert cfg.w_smooth == plnet.w_smooth == 0.2
    full = ablation.row_config("l", 0, budget, tmp_path, tmp_path / "l", progress=False)
    for name in ("head", "smoothness", "w_smooth", "w_pc", "w_lc", "photometric", "modulation", "pose"):
        assert getattr(full, name) == getattr(plnet, name), name  # row (l) is the PLNet preset
    assert (full.min_depth, full.max_depth) == (0.1, 10.0)
    control = AblationBudget(steps=7, seeds=(3,), pose="gt", frame_step=3, disparity_range=(0.5, 20))
    cfg = ablation.row_config("b", 3, control, tmp_path, tmp_path / "gt", progress=False)
    assert (cfg.pose, cfg.frame_step, cfg.min_depth, cfg.max_depth) == ("gt", 3, 0.5, 20.0)
    planar = ablation.row_config("l", 3, control, tmp_path, tmp_path / "gt", progress=False)
    assert not planar.planar_bounds and (planar.min_depth, planar.max_depth) == (0.1, 10.0)  # unbounded, as PLNet's
    baseline = runs.train_config({}, 3, control, tmp_path, tmp_path / "gt", progress=False, method="baseline")
    assert (baseline.head, baseline.min_depth) == ("disparity", 0.5)
    assert full.plugins == [] and cfg.plugins == []
    oracle = AblationBudget(steps=7, seeds=(3,), pose="gt", plugins=["gt_prior_labels"])
    assert ablation.row_config("l", 3, oracle, tmp_path, tmp_path / "o", progress=False).plugins == ["gt_prior_labels"]


def _row(row, seed, protocol, value):
    return {"row": row, "seed": seed, "protocol": protocol, **{m: value for m in METRICS}}


def test_prior_warmup_reaches_only_the_rows_with_consistency_terms(tmp_path):
    budget = AblationBudget(steps=7, seeds=(3,), prior_warmup=5)
    warm = {row: ablation.row_config(row, 3, budget, tmp_path, tmp_path / row, progress=False).prior_warmup
            for row in ROWS}
    assert warm == {"b": 0, "c": 5, "d": 5, "e": 0, "f": 0, "h": 5, "j": 5, "l": 5}


def test_a_finished_run_is_reused_only_for_the_same_config(tmp_path, monkeypatch):
    """train_run keeps depth weights only, reuses them for the same config (display fields aside),
    resumes an interrupted run of the same config and trains afresh for another."""
    import torch

    from plnet_plugin.baseline.checkpoint import load_checkpoint, save_checkpoint

    calls = []

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            self.config = config
            calls.append((config.max_steps, resume, overwrite))

        def train(self):
            out = Path(self.config.out)
            model = {"depth.w": torch.full((2,), float(self.config.max_steps)), "pose.w": torch.zeros(1000)}
            save_checkpoint({"step": self.config.max_steps, "config": self.config.to_dict(), "model": model,
                             "optimizer": {"state": torch.zeros(1000)}}, out / "checkpoints" / "last.pt")
            self.config.save(out / "config.yaml")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    config = ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l", progress=False)
    weights = runs.train_run(config)
    assert calls == [(7, None, True)] and weights == tmp_path / "l" / "model.pt"
    stored = load_checkpoint(weights)
    assert set(stored["model"]) == {"depth.w"} and "optimizer" not in stored and stored["config"] == config.to_dict()
    assert not (tmp_path / "l" / "checkpoints").exists()
    assert json.loads((tmp_path / "l" / "done.json").read_text()) == runs.run_identity(config)
    shown = dataclasses.replace(config, progress=True, log_every=1)  # display fields only
    assert runs.train_run(shown) == weights and len(calls) == 1
    capped = dataclasses.replace(config, epochs=config.epochs + 3)  # max_steps sets the length: same run
    assert runs.train_run(capped) == weights and len(calls) == 1
    longer = dataclasses.replace(config, max_steps=8)
    runs.train_run(longer)
    assert calls[-1] == (8, None, True) and float(load_checkpoint(weights)["model"]["depth.w"][0]) == 8.0
    # interrupted: config.yaml and last.pt of the same config, no done.json -> resumed
    (tmp_path / "l" / "done.json").unlink()
    Recorder(longer).train()
    calls.pop()
    runs.train_run(longer)
    assert calls[-1] == (8, tmp_path / "l" / "checkpoints" / "last.pt", False)


def test_a_run_that_keeps_its_pose_network_writes_it_beside_the_depth_weights(tmp_path, monkeypatch):
    """train_run(keep_pose=True): pose.pt holds the pose network of the last step and nothing else
    (what --init-pose reads); a finished run without it is not silently reused for that."""
    import torch

    from plnet_plugin.baseline.checkpoint import load_checkpoint, save_checkpoint

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            self.config = config

        def train(self):
            model = {"depth.w": torch.ones(2), "pose.w": torch.arange(3.0)}
            save_checkpoint({"step": 7, "config": self.config.to_dict(), "model": model,
                             "optimizer": {"state": torch.zeros(10)}}, Path(self.config.out) / "checkpoints" / "last.pt")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    config = ablation.row_config("b", 0, AblationBudget(steps=7), tmp_path, tmp_path / "b", progress=False)
    weights = runs.train_run(config, keep_pose=True)
    pose = load_checkpoint(tmp_path / "b" / "pose.pt")
    assert set(pose["model"]) == {"pose.w"} and torch.equal(pose["model"]["pose.w"], torch.arange(3.0))
    assert "optimizer" not in pose and pose["config"] == config.to_dict()
    assert set(load_checkpoint(weights)["model"]) == {"depth.w"}
    (tmp_path / "b" / "pose.pt").unlink()
    assert runs.train_run(config) == weights                        # depth only: reused
    with pytest.raises(FileNotFoundError, match="kept no pose.pt"):
        runs.train_run(config, keep_pose=True)


def test_planar_bounds_reach_the_planar_rows_and_runs_stored_without_them_stay_what_they_were(tmp_path, monkeypatch):
    """A budget's planar_bounds bounds the planar rows' head to its depth range (the disparity
    head is untouched); a done.json written without the field is an unbounded run, so it is
    reused for an unbounded config and trained afresh for a bounded one."""
    import torch

    budget = AblationBudget(steps=7, disparity_range=(0.5, 20.0), planar_bounds=True)
    bounded = ablation.row_config("l", 0, budget, tmp_path, tmp_path / "l", progress=False)
    assert bounded.planar_bounds and (bounded.min_depth, bounded.max_depth) == (0.5, 20.0)
    disparity = ablation.row_config("b", 0, budget, tmp_path, tmp_path / "b", progress=False)
    assert not disparity.planar_bounds and (disparity.min_depth, disparity.max_depth) == (0.5, 20.0)
    demo = runs.train_config({}, 0, DemoBudget(steps=7, planar_param="coefficients", start_steps=None), tmp_path,
                             tmp_path / "d", progress=False)
    assert demo.planar_bounds and (demo.min_depth, demo.max_depth) == (0.5, 20.0)  # the demo's one range
    trained = []

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            trained.append(config.planar_bounds)

        def train(self):
            raise RuntimeError("stop after recording")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    plain = dataclasses.replace(bounded, planar_bounds=False, min_depth=0.1, max_depth=10.0)
    (tmp_path / "l").mkdir()
    torch.save({"config": plain.to_dict()}, tmp_path / "l" / "model.pt")
    identity = runs.run_identity(plain)
    identity.pop("planar_bounds")
    (tmp_path / "l" / "done.json").write_text(json.dumps(identity))
    assert runs.train_run(plain) == tmp_path / "l" / "model.pt" and trained == []
    with pytest.raises(RuntimeError, match="stop after recording"):
        runs.train_run(bounded)
    assert trained == [True]


def test_planar_param_reaches_the_planar_rows_and_brings_its_own_bounds_and_start(tmp_path):
    """A ``"disparity"`` planar head takes the budget's depth range and neither the bounds nor the
    plane start of a head of coefficients; the disparity rows are unaffected, and a run stored
    before ``planar_param``, ``init_pose`` and ``motion_from`` existed is the same run."""
    budget = AblationBudget(steps=7, disparity_range=(0.5, 20.0), planar_bounds=True, planar_init_depth=3.0,
                            planar_param="disparity")
    planar = ablation.row_config("l", 0, budget, tmp_path, tmp_path / "l", progress=False)
    assert planar.planar_param == "disparity" and (planar.min_depth, planar.max_depth) == (0.5, 20.0)
    assert not planar.planar_bounds and planar.planar_init_depth is None
    assert ablation.row_config("b", 0, budget, tmp_path, tmp_path / "b", progress=False).head == "disparity"
    demo = runs.train_config({}, 0, DemoBudget(steps=7, planar_param="disparity"), tmp_path, tmp_path / "d",
                             progress=False)
    assert demo.planar_param == "disparity" and not demo.planar_bounds
    default = ablation.row_config("l", 0, AblationBudget(steps=7), tmp_path, tmp_path / "l0", progress=False)
    identity = runs.run_identity(default)
    identity.pop("planar_param")
    identity.pop("init_pose")
    identity.pop("motion_from")
    from plnet_plugin.baseline.checkpoint import stored_config

    assert runs._computed(stored_config(identity)) == runs._computed(runs.run_identity(default))
    with pytest.raises(ValueError, match="planar_param"):
        AblationBudget(planar_param="normals")


def test_prior_scale_multiplies_the_priors_of_every_row_that_has_them_and_nothing_else(tmp_path):
    """--prior-scale S: L_cos (the planar smoothness), L_pc and L_lc times S; L_ds of the disparity
    rows, the photometric loss and the rows without priors stay as they are."""
    plain, scaled = AblationBudget(steps=7), AblationBudget(steps=7, prior_scale=0.25)
    for row in ROWS:
        a = ablation.row_config(row, 0, plain, tmp_path, tmp_path / "a", progress=False)
        b = ablation.row_config(row, 0, scaled, tmp_path, tmp_path / "b", progress=False)
        assert (b.w_pc, b.w_lc) == (0.25 * a.w_pc, 0.25 * a.w_lc), row
        assert b.w_smooth == (0.25 * a.w_smooth if a.smoothness == "planar" else a.w_smooth), row
        assert (b.head, b.smoothness, b.photometric, b.prior_warmup) == (a.head, a.smoothness, a.photometric,
                                                                         a.prior_warmup), row
    assert ablation.row_config("l", 0, scaled, tmp_path, tmp_path / "l", progress=False).w_smooth == pytest.approx(0.05)
    with pytest.raises(ValueError, match="prior_scale"):
        AblationBudget(prior_scale=0.0)


def test_variants_keep_run_folders_of_their_own_so_one_work_holds_them_all(tmp_path, monkeypatch):
    """A head or prior variant trained in the WORK of the paper's settings gets other folders (only
    on the rows it changes), so it neither retrains nor overwrites the runs already there."""
    import torch

    from plnet_plugin.baseline.checkpoint import save_checkpoint

    paper = AblationBudget(steps=7)
    variant = AblationBudget(steps=7, planar_param="disparity", prior_scale=0.5)
    moved = AblationBudget(steps=7, motion_row="b", planar_init_depth=3.0)
    names = {row: (ablation.run_folder_name(row, 1, paper), ablation.run_folder_name(row, 1, variant),
                   ablation.run_folder_name(row, 1, moved)) for row in ("b", "d", "e", "l")}
    assert names == {"b": ("b_seed1", "b_seed1", "b_seed1_motion_b"),
                     "d": ("d_seed1", "d_seed1_priors-x0.5", "d_seed1_motion_b"),
                     "e": ("e_seed1", "e_seed1_planar-disparity", "e_seed1_planar-init3_motion_b"),
                     "l": ("l_seed1", "l_seed1_planar-disparity_priors-x0.5", "l_seed1_planar-init3_motion_b")}
    held = AblationBudget(steps=7, hold_depth_contrast=True)
    assert {row: (ablation.run_folder_name(row, 0, held),
                  ablation.row_config(row, 0, held, tmp_path, tmp_path / row, progress=False).hold_depth_contrast)
            for row in ("b", "d", "f", "l")} == {"b": ("b_seed0", False), "d": ("d_seed0_hold-contrast", True),
                                                 "f": ("f_seed0", False), "l": ("l_seed0_hold-contrast", True)}
    sided = AblationBudget(steps=7, line_sides="split")
    assert {row: (ablation.run_folder_name(row, 0, sided),
                  ablation.row_config(row, 0, sided, tmp_path, tmp_path / row, progress=False).line_sides)
            for row in ("b", "c", "d", "j", "l")} == {
        "b": ("b_seed0", "both"), "c": ("c_seed0", "both"), "d": ("d_seed0_sides-split", "split"),
        "j": ("j_seed0_sides-split", "split"), "l": ("l_seed0_sides-split", "split")}
    assert ablation.row_config("l", 0, paper, tmp_path, tmp_path / "p", progress=False).line_sides == "both"
    with pytest.raises(ValueError, match="line_sides"):
        AblationBudget(line_sides="left")
    decayed = AblationBudget(steps=7, lr_decay_epochs=[4])
    assert {row: (ablation.run_folder_name(row, 2, decayed),
                  ablation.row_config(row, 2, decayed, tmp_path, tmp_path / row, progress=False).lr_decay_epochs)
            for row in ("b", "l")} == {"b": ("b_seed2_lr-decay4", [4]), "l": ("l_seed2_lr-decay4", [4])}
    assert ablation.row_config("b", 2, paper, tmp_path, tmp_path / "p", progress=False).lr_decay_epochs == []
    trained = []

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            self.config = config
            trained.append(Path(config.out).name)

        def train(self):
            save_checkpoint({"step": 7, "config": self.config.to_dict(), "model": {"depth.w": torch.ones(1)}},
                            Path(self.config.out) / "checkpoints" / "last.pt")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    for budget in (paper, variant, paper):
        out = tmp_path / "runs" / ablation.run_folder_name("l", 0, budget)
        runs.train_run(ablation.row_config("l", 0, budget, tmp_path, out, progress=False))
    assert trained == ["l_seed0", "l_seed0_planar-disparity_priors-x0.5"]  # the paper's run was reused, not retrained


def test_finetune_arms_start_from_the_start_weights_with_their_rows(tmp_path):
    """benchmarks/finetune_priors.py: control is (b), d adds L_pc and L_lc to the disparity head,
    planar is row (l) on the disparity-parameterised planar head; all start from the same file and
    share the seed, hence the batches."""
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "finetune_priors.py"
    spec = importlib.util.spec_from_file_location("finetune_priors", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    tune = AblationBudget(steps=300, seeds=(0,), planar_param="disparity")
    start = tmp_path / "runs" / "b_seed0" / "model.pt"
    configs = {arm: module.arm_config(arm, 2, tune, tmp_path, tmp_path, start, 100, False) for arm in module.ARMS}
    assert all(c.init == str(start) and c.seed == 2 and c.max_steps == 300 for c in configs.values())
    assert configs["control"].head == "disparity" and configs["control"].w_pc == 0
    assert configs["d"].head == "disparity" and (configs["d"].w_pc, configs["d"].w_lc) == (2.0, 0.5)
    assert configs["d"].prior_warmup == 100 and configs["control"].prior_warmup == 0
    planar = configs["planar"]
    assert planar.head == "planar" and planar.planar_param == "disparity" and planar.w_smooth == 0.2
    assert (planar.min_depth, planar.max_depth) == (configs["control"].min_depth, configs["control"].max_depth)
    assert all(c.init_pose == str(start.parent / "pose.pt") for c in configs.values())   # the start's pose network
    assert configs["d"].out == str(tmp_path / "finetune_start_pose" / "d_seed2")
    fresh = module.arm_config("d", 2, tune, tmp_path, tmp_path, start, 100, False, pose="fresh")
    assert fresh.init_pose is None and fresh.out == str(tmp_path / "finetune" / "d_seed2")
    unaligned = module.arm_config("planar", 2, dataclasses.replace(tune, pose_refine=0), tmp_path, tmp_path, start, 0,
                                  False)
    assert unaligned.pose_refine == 0 and configs["planar"].pose_refine == 5
    assert unaligned.out == str(tmp_path / "finetune_start_pose_pose_refine0" / "planar_seed2")
    kept = dataclasses.replace(tune, keep_depth_spread=True)
    kept_configs = {arm: module.arm_config(arm, 2, kept, tmp_path, tmp_path, start, 0, False, motion="start")
                    for arm in module.ARMS}
    assert kept_configs["d"].keep_depth_spread and kept_configs["planar"].keep_depth_spread
    assert kept_configs["d"].out == str(tmp_path / "finetune_start_pose_motion_start_keep_spread" / "d_seed2")
    assert not kept_configs["control"].keep_depth_spread   # the control has no L_pc: its run is the one without
    assert kept_configs["control"].out == str(tmp_path / "finetune_start_pose_motion_start" / "control_seed2")
    against_start = module.arm_config("planar", 2, kept, tmp_path, tmp_path, start, 0, False, motion="start",
                                      spread_reference="motion")
    assert against_start.spread_reference == "motion" and against_start.keep_depth_spread
    assert against_start.out == str(tmp_path / "finetune_start_pose_motion_start_keep_spread_motion" / "planar_seed2")
    lines = {arm: module.arm_config(arm, 2, kept, tmp_path, tmp_path, start, 0, False, motion="start",
                                    spread_reference="motion", w_lc=1.0) for arm in module.ARMS}
    assert lines["d"].w_lc == 1.0 and lines["d"].w_pc == 2.0 and lines["planar"].w_lc == 1.0
    assert lines["d"].out == str(tmp_path / "finetune_start_pose_motion_start_keep_spread_motion_wlc1" / "d_seed2")
    assert lines["control"].w_lc == 0 and lines["control"].out == kept_configs["control"].out   # the same control
    assert module.DEFAULT_ARMS == ("control", "d", "planar")   # the recorded commands without --arms
    assert lines["e"].head == lines["f"].head == "planar" and lines["e"].planar_param == "disparity"
    assert (lines["e"].w_smooth, lines["f"].w_smooth) == (0.0, 0.2) and lines["f"].w_pc == lines["f"].w_lc == 0
    assert not (lines["e"].keep_depth_spread or lines["f"].keep_depth_spread)   # no L_pc / L_lc to project
    assert lines["f"].out == str(tmp_path / "finetune_start_pose_motion_start" / "f_seed2")
    split = dataclasses.replace(kept, line_sides="split")
    sides = {arm: module.arm_config(arm, 2, split, tmp_path, tmp_path, start, 0, False, motion="start",
                                    spread_reference="motion") for arm in module.ARMS}
    assert sides["d"].line_sides == sides["planar"].line_sides == "split" and sides["d"].w_lc == 0.5
    assert sides["d"].out == str(tmp_path / "finetune_start_pose_motion_start_keep_spread_motion_sides-split" / "d_seed2")
    assert sides["control"].line_sides == "both" and sides["control"].out == kept_configs["control"].out
    assert sides["f"].line_sides == "both" and sides["f"].out == lines["f"].out   # no L_lc: the same run
    assert all(c.line_sides == "both" for c in kept_configs.values())   # the recorded commands: the paper's


def test_table_means_spread_and_relative_change():
    rows = [_row("b", 0, "exact", 0.2), _row("b", 1, "exact", 0.4), _row("l", 0, "exact", 0.15),
            _row("l", 0, "pseudo", 9.0)]
    table = ablation_table(rows, "exact").splitlines()
    assert len(table) == 4  # header, rule, (b), (l)
    assert "| (b) | L_pe + L_ds | 2 | 0.3000 ± 0.1000 |" in table[2]
    assert "| (l) | L_pe + L_cos + L_pc + L_lc | 1 | 0.1500 |" in table[3]
    change = relative_change(rows, "exact")
    assert change["abs_rel"] == pytest.approx((0.15 - 0.3) / 0.3)


def test_budget_rejects_bad_values():
    with pytest.raises(ValueError, match="height"):
        AblationBudget(height=100)
    with pytest.raises(ValueError, match="seeds"):
        AblationBudget(seeds=())
    with pytest.raises(ValueError, match="pose"):
        AblationBudget(pose="imu")
    with pytest.raises(ValueError, match="disparity_range"):
        AblationBudget(disparity_range=(10.0, 0.1))
    with pytest.raises(ValueError, match="prior_warmup"):
        AblationBudget(prior_warmup=-5)
    with pytest.raises(ValueError, match="pose_refine"):
        AblationBudget(pose_refine=-1)
    with pytest.raises(ValueError, match="rows"):
        ablation.run_ablation(AblationBudget(), None, None, rows=("z",))
    with pytest.raises(ValueError, match="width"):
        DemoBudget(width=100)
    with pytest.raises(ValueError, match="steps"):
        DemoBudget(steps=0)


def test_plnet_ablate_records_the_command_as_typed_with_placeholders_for_its_folders(monkeypatch, tmp_path):
    calls = []

    def run_ablation(budget, out, work, rows, progress, command, note, name):
        calls.append((budget, rows, command, note, name))
        return {"rows": [], "seconds": {"total": 0.0}}

    monkeypatch.setattr(ablation, "run_ablation", run_ablation)
    assert cli.main(["ablate", "--steps", "3", "--rows", "b", "l", "--note", "two words", "--no-progress"]) == 0
    assert cli.main(["ablate", "--steps", "3", "--camera", "handheld", "--no-normalise-depth",
                     "--pose-translation-scale", "0.01", "--pose-refine", "0", "--name", "ablation_selfsup",
                     "--work", str(tmp_path / "w"), "--out", str(tmp_path / "w" / "out")]) == 0
    assert cli.main(["ablate", "--steps", "3", "--planar-param", "disparity", "--prior-scale", "0.25",
                     "--lr-decay-epochs", "4", "--keep-depth-spread"]) == 0
    assert cli.main(["ablate", "--steps", "3", "--rows", "c"]) == 0
    (budget, rows, command, note, name), second, third, fourth = calls
    # without --rows: the seven rows that the ablations recorded without it trained; (c) by name
    assert (second[1], fourth[1]) == (("b", "d", "e", "f", "h", "j", "l"), ("c",))
    assert (third[0].prior_scale, third[0].planar_param, budget.prior_scale) == (0.25, "disparity", 1.0)
    assert (third[0].lr_decay_epochs, budget.lr_decay_epochs) == ((4,), ())
    assert (third[0].keep_depth_spread, budget.keep_depth_spread) == (True, False)
    assert second[2].endswith("--name ablation_selfsup --work WORK --out OUT") and str(tmp_path) not in second[2]
    assert command == "plnet ablate --steps 3 --rows b l --note 'two words' --no-progress"
    assert (budget.steps, rows, note, name, budget.camera) == (3, ("b", "l"), "two words", "ablation_synthetic", "walk")
    assert (budget.pose_refine, second[0].camera, second[0].normalise_depth, second[0].pose_translation_scale,
            second[0].pose_refine, second[4]) == (None, "handheld", False, 0.01, 0, "ablation_selfsup")


@pytest.mark.slow
def test_one_step_ablation_writes_the_issue_schema(tmp_path):
    budget = AblationBudget(steps=1, height=64, width=96, batch_size=2, seeds=(0,), train_scenes=1,
                            train_frames=13, test_scenes=1, test_frames=2, pose="gt", device="cpu")
    report = ablation.run_ablation(budget, tmp_path / "results", tmp_path / "work", rows=("b", "l"),
                                   progress=False, command="pytest")
    saved = json.loads((tmp_path / "results" / "ablation_synthetic.json").read_text())
    assert saved["command"] == "pytest" and saved["budget"]["steps"] == 1 and saved["budget"]["camera"] == "walk"
    assert saved["machine"]["torch"] == torch.__version__ and saved["machine"]["cpu_capability"]   # what rounds
    rows = ("const", "b", "l")
    assert {(r["row"], r["protocol"]) for r in saved["rows"]} == {(r, p) for r in rows for p in ("pseudo", "exact")}
    for row in saved["rows"]:
        assert set(METRICS) | {"row", "seed", "protocol"} <= set(row)
        assert row["seed"] == (None if row["row"] == "const" else 0)
        assert 0 < row["abs_rel"] < 10 and 0 <= row["a1"] <= 1
    exact = {r["row"]: r for r in saved["rows"] if r["protocol"] == "exact"}
    pseudo = {r["row"]: r for r in saved["rows"] if r["protocol"] == "pseudo"}
    assert exact["b"]["abs_rel"] == pseudo["b"]["abs_rel"]  # the protocols differ only in instances
    assert math.isfinite(exact["l"]["plane_ratio"])
    # constant depth puts every pixel on the plane Z = c: perfectly flat, whatever the room
    assert exact["const"]["plane_avg_dev"] < 1e-6 and exact["const"]["plane_ratio"] < 1e-6
    assert exact["const"]["abs_rel"] > 0.05
    markdown = (tmp_path / "results" / "ablation_synthetic.md").read_text()
    assert "## exact instances" in markdown and "| (l) |" in markdown and "| (const) |" in markdown
    assert report["rows"] == saved["rows"]


def test_row_l_is_plnet_train_with_its_synthetic_defaults_and_the_pose_path_is_a_budget_setting(tmp_path):
    """Row (l) of a budget whose warm-up and schedule are the synthetic preset's trains what
    ``plnet train --seed S`` trains (the self-supervised ablation reuses it as the default run);
    the budget can switch every run back to Monodepth2's pose path."""
    from plnet_plugin.experiments.runs import DISPLAY_FIELDS

    default = TrainConfig(seed=1).resolve()
    budget = AblationBudget(steps=default.max_steps, seeds=(1,), prior_warmup=default.prior_warmup)
    row = ablation.row_config("l", 1, budget, tmp_path, tmp_path / "l", progress=False)
    ignore = set(DISPLAY_FIELDS) | {"data", "out", "epochs"}
    differ = {k for k, v in row.to_dict().items() if k not in ignore and v != getattr(default, k)}
    assert differ == set(), differ
    assert (row.normalise_depth, row.pose_translation_scale, row.pose_refine, row.frame_step) == (True, 0.1, 5, 5)
    paper = AblationBudget(steps=7, seeds=(1,), normalise_depth=False, pose_translation_scale=0.01, pose_refine=0)
    cfg = ablation.row_config("b", 1, paper, tmp_path, tmp_path / "b", progress=False)
    assert (cfg.normalise_depth, cfg.pose_translation_scale, cfg.pose_refine) == (False, 0.01, 0)


def test_a_finished_run_is_reused_whether_its_work_folder_is_named_relatively_absolutely_or_through_a_link(
        tmp_path, monkeypatch):
    """The same WORK spelt another way is the same runs: naming it ``WORK``, by its absolute path or
    through a symbolic link must not train a finished run afresh (which deletes its record)."""
    import torch

    from plnet_plugin.baseline.checkpoint import save_checkpoint

    trained = []

    class Recorder:
        def __init__(self, config, resume=None, overwrite=False):
            self.config = config
            trained.append(config.out)

        def train(self):
            save_checkpoint({"step": 7, "config": self.config.to_dict(), "model": {"depth.w": torch.ones(1)}},
                            Path(self.config.out) / "checkpoints" / "last.pt")

    monkeypatch.setattr("plnet_plugin.baseline.trainer.Trainer", Recorder)
    (tmp_path / "work").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "work", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    budget = AblationBudget(steps=7, lr_decay_epochs=(4,))
    for work in (Path("work"), tmp_path / "work", Path("link"), tmp_path / "link"):
        out = work / "runs" / ablation.run_folder_name("b", 0, budget)
        runs.train_run(ablation.row_config("b", 0, budget, work / "data", out, progress=False))
    assert trained == [str(tmp_path / "work" / "runs" / "b_seed0_lr-decay4")]
    assert runs.read_done(tmp_path / "work" / "runs" / "b_seed0_lr-decay4" / "done.json")["data"] == str(
        tmp_path / "work" / "data")
