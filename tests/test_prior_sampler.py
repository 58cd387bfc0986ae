"""PriorMaskSampler: labels from images or the cache, the dataset `prepare` form, keysets."""

import pickle

import numpy as np
import pytest
import torch

import plnet_plugin as pp
from plnet_plugin.priors.cache import prior_cache_paths, write_label_png


def room_picture(height=96, width=128):
    """Three flat regions (wall, second wall, floor) separated by straight edges."""
    img = np.zeros((height, width, 3), np.uint8)
    img[:, : width // 2] = (180, 170, 160)
    img[:, width // 2 :] = (120, 130, 150)
    img[height * 2 // 3 :, :] = (60, 50, 40)
    return img


def test_labels_find_the_flat_regions_and_edges():
    sampler = pp.PriorMaskSampler()
    img = room_picture()
    plane, line = sampler.labels(img)
    assert plane.shape == line.shape == img.shape[:2]
    # the three big flat regions are three plane instances
    corners = {plane[10, 10], plane[10, 120], plane[90, 60]}
    assert len(corners) == 3 and 0 not in corners
    # the horizontal floor edge (row 64) is a line
    assert line[63:65, 20:100].max() > 0


def test_cached_labels_are_used_and_resized(tmp_path):
    image_path = tmp_path / "scene" / "rgb" / "000003.png"
    seg, lin = prior_cache_paths(image_path)
    cached_plane = np.zeros((48, 64), np.int32)
    cached_plane[:, 32:] = 300  # above 255: 16-bit survives
    write_label_png(seg, cached_plane)
    write_label_png(lin, np.zeros((48, 64), np.int32))
    plane, line = pp.PriorMaskSampler().labels(room_picture(96, 128), image_path)
    assert plane.shape == (96, 128) and set(np.unique(plane)) == {0, 300}
    assert np.all(plane[:, 64:] == 300) and line.max() == 0
    computed, _ = pp.PriorMaskSampler(cache=False).labels(room_picture(96, 128), image_path)
    assert len(np.unique(computed)) >= 3


def test_prepare_callable_adds_tensors_and_pickles():
    sampler = pickle.loads(pickle.dumps(pp.PriorMaskSampler(num_plane_sets=32)))
    color = torch.from_numpy(room_picture()).permute(2, 0, 1).float().div(255).unsqueeze(0).repeat(3, 1, 1, 1)
    sample = sampler({"color": color, "image_path": None})
    assert sample["plane_labels"].dtype == torch.int64 and sample["plane_labels"].shape == (96, 128)
    assert sample["line_labels"].shape == (96, 128)


def test_keysets_on_batch_stay_in_instances():
    sampler = pp.PriorMaskSampler(num_plane_sets=64, num_line_sets=32)
    images = torch.from_numpy(np.stack([room_picture(), room_picture()[:, ::-1]])).permute(0, 3, 1, 2).float() / 255
    plane, line = sampler.batch_labels(images)
    keys = sampler.keysets(plane, line, generator=torch.Generator().manual_seed(0))
    idx, valid = keys["plane"]
    assert idx.shape == (2, 64, 4) and valid.all()
    owners = plane.flatten(1).gather(1, idx.flatten(1)).view(2, 64, 4)
    assert torch.all(owners == owners[..., :1]) and torch.all(owners > 0)
    lidx, lvalid = keys["line"]
    assert lidx.shape == (2, 32, 3) and lvalid.all()


def test_sampler_keysets_are_the_objectives_keysets():
    """``PriorMaskSampler.keysets`` and ``PLNetPriors.keysets`` take the same arguments and draw the
    same sets from the same generator; a map given as None is skipped by both."""
    sampler = pp.PriorMaskSampler(num_plane_sets=16, num_line_sets=8)
    priors = pp.PLNetPriors(num_plane_sets=16, num_line_sets=8)
    plane = torch.from_numpy(pp.extract_superpixels(room_picture())).long()[None]
    for maps in ((plane, plane), (plane, None), (None, plane)):
        ours, theirs = (draw.keysets(*maps, torch.Generator().manual_seed(3)) for draw in (sampler, priors))
        assert ours.keys() == theirs.keys() == {k for k, m in zip(("plane", "line"), maps) if m is not None}
        assert all(torch.equal(ours[k][0], theirs[k][0]) for k in ours)
    for draw in (sampler, priors):
        with pytest.raises(ValueError, match="line_labels"):
            draw.keysets(plane, plane[0])


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="prior_params"):
        pp.PriorMaskSampler(not_a_parameter=1)
    with pytest.raises(ValueError, match="num_plane_sets"):
        pp.PriorMaskSampler(num_plane_sets=0)


def test_cached_labels_follow_the_readers_crop(tmp_path):
    # a 640x480 cache, an image that is its 16-px-border crop resized to 288x384 (NYU)
    image_path = tmp_path / "nyu" / "scene" / "00010.jpg"
    seg, lin = prior_cache_paths(image_path)
    cached = np.zeros((480, 640), np.int32)
    cached[:, 16 + 100 :] = 7  # from column 100 of the cropped area: 100 * 384 / 608 = 63.2
    write_label_png(seg, cached)
    write_label_png(lin, np.zeros((480, 640), np.int32))
    image = np.zeros((288, 384, 3), np.uint8)
    plane, _ = pp.PriorMaskSampler().labels(image, image_path, crop_box=(16, 16, 448, 608))
    assert np.all(plane[:, :63] == 0) and np.all(plane[:, 64:] == 7)
    uncropped, _ = pp.PriorMaskSampler().labels(image, image_path)
    assert not np.array_equal(uncropped, plane)


def test_written_cache_describes_the_stored_file(tmp_path):
    import cv2

    image_path = tmp_path / "scene" / "rgb" / "000000.png"
    image_path.parent.mkdir(parents=True)
    stored = room_picture(96, 128)
    cv2.imwrite(str(image_path), cv2.cvtColor(stored, cv2.COLOR_RGB2BGR))
    small = cv2.resize(stored, (64, 48), interpolation=cv2.INTER_AREA)
    plane, _ = pp.PriorMaskSampler(write_cache=True).labels(small, image_path)
    seg, _ = prior_cache_paths(image_path)
    from plnet_plugin.priors.cache import read_label_png

    assert read_label_png(seg).shape == (96, 128)  # the file's resolution, not the sample's
    assert plane.shape == (48, 64)
