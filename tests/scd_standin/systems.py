"""SC_Depth (v1), SC_DepthV2 (auto-rectify) and SC_DepthV3 (pseudo-depth) as Lightning 1.x modules."""

from __future__ import annotations

import numpy as np
import torch
from kornia.geometry.depth import depth_to_normals
from pytorch_lightning import LightningModule

from . import losses
from .networks import DepthNet, PoseNet, RectifyNet


def _vis(img):
    return (img.detach().cpu() * 0.225 + 0.45).clamp(0, 1)


class SC_Depth(LightningModule):
    def __init__(self, hparams):
        super().__init__()
        self.save_hyperparameters()
        self.depth_net = DepthNet(self.hparams.hparams.resnet_layers)
        self.pose_net = PoseNet()

    def configure_optimizers(self):
        return [torch.optim.Adam(self.parameters(), lr=self.hparams.hparams.lr)]

    def _photo_geometry(self, tgt_img, ref_imgs, intrinsics):
        tgt_depth = self.depth_net(tgt_img)
        ref_depths = [self.depth_net(im) for im in ref_imgs]
        poses = [self.pose_net(tgt_img, im) for im in ref_imgs]
        poses_inv = [self.pose_net(im, tgt_img) for im in ref_imgs]
        terms = losses.photo_and_geometry_loss(
            tgt_img, ref_imgs, tgt_depth, ref_depths, intrinsics, poses, poses_inv, self.hparams.hparams
        )
        return tgt_depth, terms

    def training_step(self, batch, batch_idx):
        tgt_img, ref_imgs, intrinsics = batch
        tgt_depth, (loss_1, loss_2) = self._photo_geometry(tgt_img, ref_imgs, intrinsics)
        loss_3 = losses.compute_smooth_loss(tgt_depth, tgt_img)
        h = self.hparams.hparams
        loss = h.photo_weight * loss_1 + h.geometry_weight * loss_2 + h.smooth_weight * loss_3
        self.log("train/total_loss", loss)
        self.log("train/photo_loss", loss_1)
        return loss

    def validation_step(self, batch, batch_idx):
        if self.hparams.hparams.val_mode == "depth":
            tgt_img, gt_depth = batch
            tgt_depth = self.depth_net(tgt_img)
            errs = losses.compute_errors(gt_depth, tgt_depth, self.hparams.hparams.dataset_name)
            errs = {"abs_rel": errs[1], "a1": errs[6]}
        else:
            tgt_img, ref_imgs, intrinsics = batch
            tgt_depth, terms = self._photo_geometry(tgt_img, ref_imgs, intrinsics)
            errs = {"photo_loss": terms[0].item()}
        if self.global_step >= 1 and batch_idx < 1:
            self.logger.experiment.add_images("val/img", _vis(tgt_img[:1]), self.current_epoch)
        return errs

    def validation_epoch_end(self, outputs):
        key = "abs_rel" if self.hparams.hparams.val_mode == "depth" else "photo_loss"
        self.log("val_loss", np.array([x[key] for x in outputs]).mean())


class SC_DepthV2(SC_Depth):
    def __init__(self, hparams):
        super().__init__(hparams)
        self.rectify_net = RectifyNet()

    def training_step(self, batch, batch_idx):
        tgt_img, ref_imgs, intrinsics = batch
        tgt_depth = self.depth_net(tgt_img)
        rot = [self.rectify_net(tgt_img, ref) for ref in ref_imgs]
        warped = [losses.inverse_rotation_warp(ref, r, intrinsics) for ref, r in zip(ref_imgs, rot)]
        ref_depths = [self.depth_net(im) for im in warped]
        poses = [self.pose_net(tgt_img, im) for im in warped]
        poses_inv = [self.pose_net(im, tgt_img) for im in warped]
        loss_1, loss_2 = losses.photo_and_geometry_loss(
            tgt_img, warped, tgt_depth, ref_depths, intrinsics, poses, poses_inv, self.hparams.hparams
        )
        h = self.hparams.hparams
        loss_rc = torch.stack(rot).abs().mean()
        loss = h.photo_weight * loss_1 + h.geometry_weight * loss_2 + h.rot_c_weight * loss_rc
        self.log("train/total_loss", loss)
        if self.global_step % 100 == 0:
            self.logger.experiment.add_images("train/tgt_ref_warp", _vis(torch.cat([tgt_img[:1], warped[0][:1]], 2)), self.global_step)
        return loss


class SC_DepthV3(SC_Depth):
    def training_step(self, batch, batch_idx):
        tgt_img, tgt_pseudo_depth, ref_imgs, intrinsics = batch
        tgt_depth, (loss_1, loss_2, dynamic_mask) = self._photo_geometry(tgt_img, ref_imgs, intrinsics)
        loss_3 = (depth_to_normals(tgt_depth, intrinsics) - depth_to_normals(tgt_pseudo_depth, intrinsics)).abs().mean()
        h = self.hparams.hparams
        loss = h.photo_weight * loss_1 + h.geometry_weight * loss_2 + h.normal_matching_weight * loss_3
        self.log("train/total_loss", loss)
        self.log("train/dynamic_mask", dynamic_mask.mean())
        return loss
