"""A stand-in for JiawangBian/sc_depth_pl (bf45d4d), written from its structure for the adapter tests.

It keeps what the adapter meets in the real framework: ``SC_Depth``, ``SC_DepthV2`` and
``SC_DepthV3`` LightningModules built from an argparse ``hparams`` namespace
(``save_hyperparameters()``, read back as ``self.hparams.hparams``); their batches ``(tgt, refs, K)``
and ``(tgt, pseudo_depth, refs, K)`` of normalised images ((x - 0.45) / 0.225); ``depth_net(img)``
returning the finest of four decoder scales as depth, through sc_depth_pl's decoder layout;
Lightning 1.x ``validation_epoch_end(outputs)``; and images written with
``self.logger.experiment.add_images``. The encoders are tiny, and the losses simplified (no SSIM,
no ranking losses).
"""
