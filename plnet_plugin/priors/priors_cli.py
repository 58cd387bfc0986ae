"""``plnet priors``: fill the prior cache of a folder of images (:mod:`plnet_plugin.priors.cache`).

Example::

    plnet priors data/train --workers 4          # writes data/train/<scene>/priors/*.png
    plnet priors data/train --out cache/ --skip-bad
"""

from __future__ import annotations

import argparse
import concurrent.futures
import logging
import multiprocessing
import os
import sys
from pathlib import Path

import cv2

from plnet_plugin.arguments import existing_dir, int_at_least, output_dir
from plnet_plugin.images import IMAGE_SUFFIXES, ImageReadError
from plnet_plugin.priors.cache import cache_or_compute, find_images
from plnet_plugin.priors.layout import prior_cache_paths, write_manifest

logger = logging.getLogger(__name__)


def _cache_one(image_path: Path, seg_path: Path, line_path: Path, overwrite: bool) -> str:
    """Compute and write the default priors of one image unless cached; "cached" or "written"."""
    maps = cache_or_compute(seg_path, line_path, image_path, write=True, overwrite=overwrite)
    return "cached" if maps.from_cache else "written"


def _init_worker() -> None:
    """Pool workers run one OpenCV thread each (the pool is the parallelism)."""
    cv2.setNumThreads(1)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``plnet priors``."""
    parser.add_argument("src_dir", metavar="SRC_DIR", type=existing_dir, help="folder searched recursively for png/jpg images")
    parser.add_argument("--out", type=output_dir, default=None, metavar="DIR",
                        help="write the cache under DIR, mirroring the layout of SRC_DIR, with DIR/priors.json naming "
                             "SRC_DIR (read with plnet train/eval --prior-cache-dir DIR; default: beside the images)")
    parser.add_argument("--workers", type=int_at_least(1), default=min(4, os.cpu_count() or 1), metavar="N",
                        help="worker processes; 1 runs in this process (default: min(4, CPUs))")
    parser.add_argument("--skip-bad", action="store_true", help="log unreadable images and continue instead of failing")
    parser.add_argument("--overwrite", action="store_true", help="recompute images whose cache is already complete")


def main(args: argparse.Namespace) -> int:
    """Run ``plnet priors``; raises ValueError when SRC_DIR holds no image and :class:`ImageReadError`
    on an unreadable image without ``--skip-bad`` (``plnet`` reports either in one line, exit 2)."""
    from tqdm import tqdm

    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="plnet priors: %(message)s")
    images = find_images(args.src_dir)
    if not images:
        raise ValueError(f"SRC_DIR {str(args.src_dir)!r} holds no {'/'.join(IMAGE_SUFFIXES)} images")
    roots = (args.src_dir, args.out) if args.out is not None else (None, None)
    if args.out is not None:
        write_manifest(args.out, args.src_dir)
    jobs = [(path, *prior_cache_paths(path, *roots), args.overwrite) for path in images]
    counts = {"written": 0, "cached": 0, "bad": 0}
    progress = tqdm(total=len(jobs), desc="priors", unit="img", file=sys.stderr, disable=None)
    executor = None
    try:
        if args.workers == 1:
            results = ((job[0], _run(_cache_one, job)) for job in jobs)
        else:
            # workers start from a clean process (not a fork of this one, whose OpenCV/torch
            # thread pools may be busy): forkserver where the platform has it, else spawn
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            executor = concurrent.futures.ProcessPoolExecutor(
                args.workers, mp_context=multiprocessing.get_context(method), initializer=_init_worker
            )
            futures = {executor.submit(_cache_one, *job): job[0] for job in jobs}
            results = ((futures[f], _outcome(f)) for f in concurrent.futures.as_completed(futures))
        for image_path, outcome in results:
            progress.update()
            if isinstance(outcome, ImageReadError):
                if not args.skip_bad:
                    raise ImageReadError(f"{outcome} (--skip-bad skips unreadable images)")
                logger.warning("skipping: %s", outcome)
                counts["bad"] += 1
            else:
                counts[outcome] += 1
    finally:
        progress.close()
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
    logger.info("%d images: %d written, %d already cached, %d unreadable skipped",
                len(jobs), counts["written"], counts["cached"], counts["bad"])
    return 0


def _run(function, job):
    """Call ``function(*job)``, returning an :class:`ImageReadError` instead of raising it."""
    try:
        return function(*job)
    except ImageReadError as exc:
        return exc


def _outcome(future: concurrent.futures.Future):
    """A finished future's result, or its :class:`ImageReadError`."""
    exc = future.exception()
    if isinstance(exc, ImageReadError):
        return exc
    return future.result()
