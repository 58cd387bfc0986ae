"""``python train_ddp.py DATA OUT``: the adapter's 5-line integration under ``strategy="ddp"`` on 2 CPU processes.

Lightning's DDP launcher runs this script again for rank 1. Each rank writes ``OUT/rank<r>.pt``:
the world size, the target images' sums of the batches it trained on, and its depth network's
parameters after training.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytorch_lightning as pl
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plnet_plugin.adapters import sc_depth as scd  # noqa: E402

scd.apply_compat_shims()

from scd_standin.config import get_opts  # noqa: E402
from scd_standin.systems import SC_Depth  # noqa: E402


class Record(pl.Callback):
    def __init__(self):
        self.sums = []

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        self.sums.append(batch[0].sum().item())


if __name__ == "__main__":
    data, out = sys.argv[1], Path(sys.argv[2])
    torch.manual_seed(0)
    system = scd.with_priors(SC_Depth, method="plnet")(get_opts(["--dataset_name", "tum"]))
    dm = scd.DataModule("synthetic", data=data, height=64, width=96, batch_size=2, num_workers=0, frame_step=2)
    record = Record()
    trainer = pl.Trainer(
        strategy="ddp", devices=2, accelerator="cpu", max_steps=2, limit_val_batches=1, num_sanity_val_steps=0,
        enable_progress_bar=False, enable_model_summary=False, default_root_dir=str(out), callbacks=[record],
        logger=False, enable_checkpointing=False,
    )
    trainer.fit(system, dm)
    params = torch.cat([p.detach().flatten() for p in system.depth_net.parameters()])
    torch.save({"world_size": trainer.world_size, "sums": record.sums, "params": params}, out / f"rank{trainer.global_rank}.pt")
