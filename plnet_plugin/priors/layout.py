"""Where the cached prior label maps of an image live: beside it, or in a mirrored ``--out`` cache.

An image ``<scene>/rgb/000123.png`` caches to ``<scene>/priors/000123_seg.png`` and
``<scene>/priors/000123_line.png``; an image that is not inside an ``rgb/`` folder caches to a
``priors/`` folder beside it. ``plnet priors SRC --out DIR`` writes the same layout under DIR,
mirrored from SRC, and records SRC in ``DIR/priors.json`` (:func:`write_manifest`), from which a
:class:`MirroredCache` finds the maps of any image under SRC.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

#: Name of the cache folder.
PRIORS_DIR = "priors"
#: Name of the image folder of the dataset layout.
RGB_DIR = "rgb"
#: File in the root of a ``plnet priors --out DIR`` cache naming the source folder it mirrors.
MANIFEST = "priors.json"


def prior_cache_paths(image_path, src_root=None, out_root=None) -> tuple[Path, Path]:
    """Cache paths ``(seg_path, line_path)`` of an image.

    Args:
        image_path: the image file, e.g. ``<scene>/rgb/000123.png``.
        src_root, out_root: both given: the cache path is mirrored from under ``src_root`` to
            under ``out_root`` (``plnet priors SRC --out OUT``); ``image_path`` must then lie
            under ``src_root``.

    Returns:
        ``<scene>/priors/000123_seg.png`` and ``<scene>/priors/000123_line.png`` (for an image
        outside an ``rgb/`` folder, ``priors/`` beside the image).

    Example:
        >>> [p.as_posix() for p in prior_cache_paths("s/rgb/000123.png")]
        ['s/priors/000123_seg.png', 's/priors/000123_line.png']
        >>> [p.as_posix() for p in prior_cache_paths("a/b/x.jpg", "a", "out")]
        ['out/b/priors/x_seg.png', 'out/b/priors/x_line.png']
    """
    if (src_root is None) != (out_root is None):
        raise ValueError(f"src_root and out_root must be given together, got {src_root!r} and {out_root!r}")
    image_path = Path(image_path)
    folder = image_path.parent
    cache_dir = (folder.parent if folder.name == RGB_DIR else folder) / PRIORS_DIR
    if src_root is not None:
        try:
            relative = cache_dir.relative_to(Path(src_root))
        except ValueError:
            raise ValueError(f"image_path {str(image_path)!r} is not under src_root {str(src_root)!r}") from None
        cache_dir = Path(out_root) / relative
    stem = image_path.stem
    return cache_dir / f"{stem}_seg.png", cache_dir / f"{stem}_line.png"


def write_manifest(out_root, src_root) -> Path:
    """Record in ``out_root`` (a ``plnet priors SRC --out DIR`` cache) the source folder it mirrors."""
    path = Path(out_root) / MANIFEST
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"source": str(Path(src_root).absolute())}, indent=1) + "\n")
    return path


@dataclass(frozen=True)
class MirroredCache:
    """A cache written by ``plnet priors SRC --out DIR``: DIR mirrors the folders of SRC.

    Attributes:
        source: SRC, the folder whose images it caches (absolute).
        root: DIR.
    """

    source: Path
    root: Path

    @classmethod
    def open(cls, cache_dir) -> MirroredCache:
        """The cache in ``cache_dir``, from its ``priors.json``.

        Raises:
            ValueError: ``cache_dir`` has no ``priors.json`` (it was not written by ``plnet priors --out``),
                or one that is not a JSON object naming its ``source`` folder.
        """
        manifest = Path(cache_dir) / MANIFEST
        if not manifest.is_file():
            raise ValueError(f"prior cache dir {str(cache_dir)!r} has no {MANIFEST}: write it with plnet priors SRC --out DIR")
        try:
            source = json.loads(manifest.read_text())["source"]
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{manifest} must be a JSON object with the cached folder as 'source' "
                             f"({type(exc).__name__}: {exc}); write it again with plnet priors SRC --out DIR") from None
        if not isinstance(source, str):
            raise ValueError(f"{manifest}: 'source' must be a folder path, got {source!r}")
        return cls(Path(source), Path(cache_dir))

    def paths(self, image_path) -> tuple[Path, Path]:
        """:func:`prior_cache_paths` mirrored into :attr:`root` for an image under :attr:`source`,
        else the default paths beside the image.

        Example:
            >>> cache = MirroredCache(Path("/data/train"), Path("cache"))
            >>> [p.as_posix() for p in cache.paths("/data/train/s/rgb/000001.png")]
            ['cache/s/priors/000001_seg.png', 'cache/s/priors/000001_line.png']
            >>> cache.paths("/elsewhere/x.png")[0].as_posix()
            '/elsewhere/priors/x_seg.png'
        """
        image = Path(image_path).absolute()
        if self.source in image.parents:
            return prior_cache_paths(image, self.source, self.root)
        return prior_cache_paths(image_path)


def find_cache_paths(image_path, cache: MirroredCache | None = None) -> tuple[Path, Path]:
    """The cache paths of an image: in ``cache`` (a ``plnet priors --out`` cache) when it mirrors a
    folder holding the image, else beside the image (:func:`prior_cache_paths`)."""
    return prior_cache_paths(image_path) if cache is None else cache.paths(image_path)
