"""The stand-in ``Trainer``: Monodepth2's attribute names, method names and dict keys on tiny nets.

Differences from the real trainer that do not matter to the adapter: tiny networks, only the
"separate_resnet" pose model with frame pairs, random images instead of KITTI, and ``log`` keeps
the scalars in ``self.logged`` instead of writing TensorBoard events.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image
from torch import optim
from torch.utils.data import DataLoader, Dataset
from torchvision import transforms

from . import networks
from .layers import BackprojectDepth, Project3D, SSIM, disp_to_depth, get_smooth_loss, transformation_from_parameters

#: the option names the adapter and the stand-in read, with Monodepth2's defaults except where the
#: stand-in must be small (height, width, batch_size, num_workers, weights_init, no_cuda)
DEFAULT_OPTIONS = dict(
    data_path="", log_dir="", model_name="standin", height=64, width=64, scales=[0, 1, 2, 3],
    frame_ids=[0, -1, 1], min_depth=0.1, max_depth=100.0, disparity_smoothness=1e-3, batch_size=2,
    learning_rate=1e-4, num_epochs=1, scheduler_step_size=15, v1_multiscale=False,
    avg_reprojection=False, disable_automasking=False, predictive_mask=False, no_ssim=False,
    weights_init="scratch", pose_model_input="pairs", pose_model_type="separate_resnet",
    num_layers=18, use_stereo=False, no_cuda=True, num_workers=0, log_frequency=250,
    save_frequency=1,
)


def make_options(**overrides) -> argparse.Namespace:
    """An options namespace like ``MonodepthOptions().parse()`` returns."""
    unknown = set(overrides) - set(DEFAULT_OPTIONS)
    if unknown:
        raise ValueError(f"unknown options {sorted(unknown)}")
    return argparse.Namespace(**{**DEFAULT_OPTIONS, **overrides})


class RandomFramesDataset(Dataset):
    """Random images in Monodepth2's input dict, built like its MonoDataset (needs the compat shims)."""

    def __init__(self, height, width, frame_idxs, num_scales, length=4, is_train=False):
        self.height, self.width, self.frame_idxs = height, width, frame_idxs
        self.num_scales, self.length, self.is_train = num_scales, length, is_train
        self.interp = Image.ANTIALIAS
        self.jitter = dict(brightness=(0.8, 1.2), contrast=(0.8, 1.2), saturation=(0.8, 1.2), hue=(-0.1, 0.1))
        self.resize = {
            i: transforms.Resize((height // 2**i, width // 2**i), interpolation=self.interp)
            for i in range(num_scales)
        }
        self.K = np.array([[0.58, 0, 0.5, 0], [0, 1.92, 0.5, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=np.float32)

    def __len__(self):
        return self.length

    def __getitem__(self, index):
        rng = np.random.default_rng(index)
        color_aug = transforms.ColorJitter.get_params(*self.jitter.values()) if self.is_train else (lambda x: x)
        to_tensor = transforms.ToTensor()
        inputs = {}
        for i in self.frame_idxs:
            image = Image.fromarray(rng.integers(0, 255, (self.height, self.width, 3), dtype=np.uint8))
            for s in range(self.num_scales):
                scaled = self.resize[s](image)
                inputs[("color", i, s)] = to_tensor(scaled)
                inputs[("color_aug", i, s)] = to_tensor(color_aug(scaled))
        for s in range(self.num_scales):
            K = self.K.copy()
            K[0, :] *= self.width // 2**s
            K[1, :] *= self.height // 2**s
            inputs[("K", s)] = torch.from_numpy(K)
            inputs[("inv_K", s)] = torch.from_numpy(np.linalg.pinv(K))
        return inputs


class Trainer:
    def __init__(self, options):
        self.opt = options
        self.models = {}
        self.parameters_to_train = []
        self.device = torch.device("cpu" if self.opt.no_cuda else "cuda")
        self.num_scales = len(self.opt.scales)
        self.num_input_frames = len(self.opt.frame_ids)
        self.num_pose_frames = 2
        self.use_pose_net = True

        pretrained = self.opt.weights_init == "pretrained"
        self.models["encoder"] = networks.ResnetEncoder(self.opt.num_layers, pretrained)
        self.models["depth"] = networks.DepthDecoder(self.models["encoder"].num_ch_enc, self.opt.scales)
        self.models["pose_encoder"] = networks.ResnetEncoder(self.opt.num_layers, pretrained, num_input_images=2)
        self.models["pose"] = networks.PoseDecoder(self.models["pose_encoder"].num_ch_enc, 1, 2)
        for model in self.models.values():
            model.to(self.device)
            self.parameters_to_train += list(model.parameters())

        self.model_optimizer = optim.Adam(self.parameters_to_train, self.opt.learning_rate)
        self.model_lr_scheduler = optim.lr_scheduler.StepLR(self.model_optimizer, self.opt.scheduler_step_size, 0.1)

        h, w, frames = self.opt.height, self.opt.width, self.opt.frame_ids
        train_dataset = RandomFramesDataset(h, w, frames, 4, length=4, is_train=True)
        val_dataset = RandomFramesDataset(h, w, frames, 4, length=2)
        self.num_total_steps = len(train_dataset) // self.opt.batch_size * self.opt.num_epochs
        self.train_loader = DataLoader(train_dataset, self.opt.batch_size, True, num_workers=self.opt.num_workers, drop_last=True)
        self.val_loader = DataLoader(val_dataset, self.opt.batch_size, True, num_workers=self.opt.num_workers, drop_last=True)
        self.val_iter = iter(self.val_loader)

        self.logged = {"train": [], "val": []}
        if not self.opt.no_ssim:
            self.ssim = SSIM().to(self.device)
        self.backproject_depth = {}
        self.project_3d = {}
        for scale in self.opt.scales:
            hs, ws = h // 2**scale, w // 2**scale
            self.backproject_depth[scale] = BackprojectDepth(self.opt.batch_size, hs, ws).to(self.device)
            self.project_3d[scale] = Project3D(self.opt.batch_size, hs, ws).to(self.device)

    def set_train(self):
        for m in self.models.values():
            m.train()

    def set_eval(self):
        for m in self.models.values():
            m.eval()

    def train(self):
        self.epoch = 0
        self.step = 0
        self.start_time = time.time()
        for self.epoch in range(self.opt.num_epochs):
            self.run_epoch()

    def run_epoch(self):
        self.set_train()
        for batch_idx, inputs in enumerate(self.train_loader):
            outputs, losses = self.process_batch(inputs)
            self.model_optimizer.zero_grad()
            losses["loss"].backward()
            self.model_optimizer.step()
            if batch_idx % self.opt.log_frequency == 0:
                self.log("train", inputs, outputs, losses)
                self.val()
            self.step += 1
        self.model_lr_scheduler.step()

    def process_batch(self, inputs):
        for key, ipt in inputs.items():
            inputs[key] = ipt.to(self.device)
        features = self.models["encoder"](inputs["color_aug", 0, 0])
        outputs = self.models["depth"](features)
        outputs.update(self.predict_poses(inputs, features))
        self.generate_images_pred(inputs, outputs)
        losses = self.compute_losses(inputs, outputs)
        return outputs, losses

    def predict_poses(self, inputs, features):
        outputs = {}
        for f_i in self.opt.frame_ids[1:]:
            pair = [inputs["color_aug", f_i, 0], inputs["color_aug", 0, 0]]
            if f_i > 0:
                pair = pair[::-1]
            axisangle, translation = self.models["pose"]([self.models["pose_encoder"](torch.cat(pair, 1))])
            outputs[("axisangle", 0, f_i)] = axisangle
            outputs[("translation", 0, f_i)] = translation
            outputs[("cam_T_cam", 0, f_i)] = transformation_from_parameters(
                axisangle[:, 0], translation[:, 0], invert=(f_i < 0)
            )
        return outputs

    def val(self):
        self.set_eval()
        try:
            inputs = self.val_iter.next()
        except StopIteration:
            self.val_iter = iter(self.val_loader)
            inputs = self.val_iter.next()
        with torch.no_grad():
            outputs, losses = self.process_batch(inputs)
            self.log("val", inputs, outputs, losses)
        self.set_train()

    def generate_images_pred(self, inputs, outputs):
        for scale in self.opt.scales:
            disp = outputs[("disp", scale)]
            source_scale = scale if self.opt.v1_multiscale else 0
            if not self.opt.v1_multiscale:
                disp = F.interpolate(disp, [self.opt.height, self.opt.width], mode="bilinear", align_corners=False)
            _, depth = disp_to_depth(disp, self.opt.min_depth, self.opt.max_depth)
            outputs[("depth", 0, scale)] = depth
            for frame_id in self.opt.frame_ids[1:]:
                points = self.backproject_depth[source_scale](depth, inputs[("inv_K", source_scale)])
                grid = self.project_3d[source_scale](points, inputs[("K", source_scale)], outputs[("cam_T_cam", 0, frame_id)])
                outputs[("sample", frame_id, scale)] = grid
                outputs[("color", frame_id, scale)] = F.grid_sample(
                    inputs[("color", frame_id, source_scale)], grid, padding_mode="border", align_corners=False
                )

    def compute_reprojection_loss(self, pred, target):
        l1 = (target - pred).abs().mean(1, True)
        if self.opt.no_ssim:
            return l1
        return 0.85 * self.ssim(pred, target).mean(1, True) + 0.15 * l1

    def compute_losses(self, inputs, outputs):
        losses = {}
        total_loss = 0
        for scale in self.opt.scales:
            source_scale = scale if self.opt.v1_multiscale else 0
            target = inputs[("color", 0, source_scale)]
            reprojection = torch.cat(
                [self.compute_reprojection_loss(outputs[("color", f, scale)], target) for f in self.opt.frame_ids[1:]], 1
            )
            if not self.opt.disable_automasking:
                identity = torch.cat(
                    [self.compute_reprojection_loss(inputs[("color", f, source_scale)], target) for f in self.opt.frame_ids[1:]], 1
                )
                reprojection = torch.cat([identity + 1e-5 * torch.randn_like(identity), reprojection], 1)
            loss = reprojection.min(1)[0].mean()
            disp = outputs[("disp", scale)]
            norm_disp = disp / (disp.mean((2, 3), True) + 1e-7)
            loss = loss + self.opt.disparity_smoothness * get_smooth_loss(norm_disp, inputs[("color", 0, scale)]) / 2**scale
            total_loss = total_loss + loss
            losses["loss/{}".format(scale)] = loss
        losses["loss"] = total_loss / self.num_scales
        return losses

    def log(self, mode, inputs, outputs, losses):
        for s in self.opt.scales:
            disp = outputs[("disp", s)][0]
            if not torch.isfinite(disp).all():
                raise RuntimeError(f"non-finite disparity at scale {s}")
        self.logged[mode].append({name: float(value.detach()) for name, value in losses.items()})
