"""Line prior: LSD line segments and their pixel supports.

PLNet (Sec. 3.3) detects straight segments with LSD, keeps those longer than a tenth of the image
diagonal and labels every pixel closer than one pixel to a segment with that segment's id. This
module does the same with OpenCV's LSD (``cv2.createLineSegmentDetector`` or, where a build moved
it there, ``cv2.ximgproc.createLineSegmentDetector``) and a vectorised rasteriser that measures the
distance to the *finite* segment, so horizontal, vertical and oblique segments all get their
pixels and no pixel beyond an endpoint (farther than ``distance``) is labelled.

Coordinates are OpenCV's: pixel (u, v) is the centre of column u and row v.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from .superpixels import as_rgb_uint8

#: LSD refinement modes by name.
LSD_REFINE = {"none": cv2.LSD_REFINE_NONE, "standard": cv2.LSD_REFINE_STD, "advanced": cv2.LSD_REFINE_ADV}


@functools.cache
def _lsd_factory():
    """The first working ``createLineSegmentDetector`` of ``cv2`` and ``cv2.ximgproc`` (probed once)."""
    errors = []
    for owner_name in ("cv2", "cv2.ximgproc"):
        owner = cv2 if owner_name == "cv2" else getattr(cv2, "ximgproc", None)
        create = getattr(owner, "createLineSegmentDetector", None)
        if create is None:
            errors.append(f"{owner_name}.createLineSegmentDetector is missing")
            continue
        try:
            create(cv2.LSD_REFINE_NONE).detect(np.zeros((8, 8), np.uint8))
        except cv2.error as exc:
            errors.append(f"{owner_name}.createLineSegmentDetector failed: {exc}".strip())
            continue
        return create
    raise RuntimeError(
        "no working OpenCV line segment detector (LSD): "
        + "; ".join(errors)
        + f" (cv2 {cv2.__version__}); install opencv-contrib-python-headless >= 4.5.4"
    )


def create_line_detector(refine: str = "none", scale: float = 0.8):
    """Create OpenCV's LSD detector, looking for it in ``cv2`` and in ``cv2.ximgproc``.

    Args:
        refine: ``"none"``, ``"standard"`` or ``"advanced"`` (LSD's refinement modes).
        scale: image scale LSD works at, in (0, 1].

    Returns:
        a ``cv2.LineSegmentDetector``.

    Raises:
        RuntimeError: when neither place offers a working LSD (OpenCV 4.1-4.5.3 shipped a stub).
    """
    if refine not in LSD_REFINE:
        raise ValueError(f"refine must be one of {sorted(LSD_REFINE)}, got {refine!r}")
    if not 0 < scale <= 1:
        raise ValueError(f"scale must be in (0, 1], got {scale}")
    return _lsd_factory()(LSD_REFINE[refine], float(scale))


def segment_lengths(segments: np.ndarray) -> np.ndarray:
    """Lengths of (K, 4) segments x1, y1, x2, y2 -> (K,) in the same dtype."""
    return np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])


def _check_segments(segments) -> np.ndarray:
    array = np.asarray(segments, dtype=np.float64)
    if array.size == 0:
        return array.reshape(0, 4)
    if array.ndim != 2 or array.shape[1] != 4:
        raise ValueError(f"segments must have shape (K, 4) (x1, y1, x2, y2), got {tuple(array.shape)}")
    if not np.isfinite(array).all():
        raise ValueError("segments must be finite, got NaN or infinity")
    return array


def rasterize_segments(segments, height: int, width: int, distance: float = 1.0) -> np.ndarray:
    """Label the pixels closer than ``distance`` to each finite segment.

    Candidate pixels are gathered in one vectorised step: for every segment, each integer
    position along its major axis (x for shallow, y for steep segments, extended by ``distance``
    beyond the endpoints) with a fixed window of ``2 * ceil(sqrt(2) * distance) + 2`` positions
    across it, which covers every pixel within ``distance``. The exact point-to-segment distance
    then decides. A pixel near several segments goes to the longest of them (ties: lower index).

    Args:
        segments: (K, 4) array-like x1, y1, x2, y2 in pixels (pixel centres at integers).
        height, width: output size.
        distance: a pixel belongs to a segment when its centre is strictly closer than this.
            Default 1.0 (paper).

    Returns:
        (H, W) int32 labels: 0 = none, ``segments[i]`` -> label ``i + 1``. A segment that wins no
        pixel (outside the image, or covered by longer ones) keeps its id: the label simply
        does not occur, and ids are not renumbered.

    Example:
        >>> labels = rasterize_segments([[1.0, 2.0, 6.0, 2.0]], height=5, width=8)
        >>> labels.tolist()[1:4]
        [[0, 0, 0, 0, 0, 0, 0, 0], [0, 1, 1, 1, 1, 1, 1, 0], [0, 0, 0, 0, 0, 0, 0, 0]]
    """
    segments = _check_segments(segments)
    if int(height) != height or int(width) != width or height < 1 or width < 1:
        raise ValueError(f"height and width must be positive integers, got {height}, {width}")
    if not (math.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive finite number, got {distance}")
    height, width = int(height), int(width)
    labels = np.zeros((height, width), dtype=np.int32)
    if segments.shape[0] == 0:
        return labels
    x1, y1, x2, y2 = segments.T
    steep = np.abs(y2 - y1) > np.abs(x2 - x1)
    # (u, v): major and minor coordinates of the endpoints.
    u1, u2 = np.where(steep, y1, x1), np.where(steep, y2, x2)
    v1, v2 = np.where(steep, x1, y1), np.where(steep, x2, y2)
    du = u2 - u1
    slope = np.divide(v2 - v1, du, out=np.zeros_like(du), where=du != 0)
    u_lo, u_hi = np.minimum(u1, u2), np.maximum(u1, u2)
    u_extent = np.where(steep, height, width) - 1
    first = np.clip(np.ceil(u_lo - distance), 0, u_extent).astype(np.int64)
    last = np.clip(np.floor(u_hi + distance), 0, u_extent).astype(np.int64)
    counts = np.maximum(last - first + 1, 0)
    visible = (u_hi + distance >= 0) & (u_lo - distance <= u_extent)
    counts = np.where(visible, counts, 0)
    owner = np.repeat(np.arange(segments.shape[0]), counts)
    start = np.cumsum(counts) - counts
    u = first[owner] + np.arange(owner.shape[0]) - start[owner]
    # window centre on the segment's minor coordinate at u (clamped to the segment's span)
    v_centre = v1[owner] + (np.clip(u, u_lo[owner], u_hi[owner]) - u1[owner]) * slope[owner]
    reach = math.sqrt(2.0) * distance
    window = np.arange(2 * math.ceil(reach) + 2)
    v = np.floor(v_centre - reach)[:, None].astype(np.int64) + window[None, :]
    u = np.broadcast_to(u[:, None], v.shape)
    owner = np.broadcast_to(owner[:, None], v.shape)
    px = np.where(steep[owner], v, u).ravel()
    py = np.where(steep[owner], u, v).ravel()
    owner = owner.ravel()
    inside = (px >= 0) & (px < width) & (py >= 0) & (py < height)
    px, py, owner = px[inside], py[inside], owner[inside]
    # exact distance from the pixel centre to the finite segment
    ax, ay = x1[owner], y1[owner]
    bx, by = x2[owner] - ax, y2[owner] - ay
    length2 = bx * bx + by * by
    t = np.divide((px - ax) * bx + (py - ay) * by, length2, out=np.zeros_like(length2), where=length2 > 0)
    t = np.clip(t, 0.0, 1.0)
    near = np.hypot(px - ax - t * bx, py - ay - t * by) < distance
    flat, owner = (py * width + px)[near], owner[near]
    # longest segment wins; rank 0 = longest
    rank = np.empty(segments.shape[0], dtype=np.int64)
    rank[np.argsort(-segment_lengths(segments), kind="stable")] = np.arange(segments.shape[0])
    order = np.lexsort((rank[owner], flat))
    flat, owner = flat[order], owner[order]
    winner = np.ones(flat.shape[0], dtype=bool)
    winner[1:] = flat[1:] != flat[:-1]
    labels.ravel()[flat[winner]] = owner[winner] + 1
    return labels


def detect_segments(
    gray_uint8: np.ndarray,
    min_length_ratio: float = 0.1,
    scale: float = 0.8,
    refine: str = "none",
) -> np.ndarray:
    """LSD segments of a grey image longer than ``min_length_ratio`` of its diagonal.

    With ``scale < 1`` LSD reports positions shifted by ``-(1/scale - 1)/2`` pixels (its
    down-sampling moves the pixel-centre origin; measured: a step edge at x = 199.5 comes out
    at 199.37 for scale 0.8 and 199.01 for 0.5); this shift is added back.

    Args:
        gray_uint8: (H, W) uint8 image.
        min_length_ratio: keep segments strictly longer than this fraction of the diagonal.
        scale, refine: LSD parameters, see :func:`create_line_detector`.

    Returns:
        (K, 4) float32 segments x1, y1, x2, y2, longest first.
    """
    if not isinstance(gray_uint8, np.ndarray) or gray_uint8.dtype != np.uint8 or gray_uint8.ndim != 2:
        raise ValueError(f"gray_uint8 must be an (H, W) uint8 numpy array, got {getattr(gray_uint8, 'shape', type(gray_uint8))}")
    if not 0 <= min_length_ratio < 1:
        raise ValueError(f"min_length_ratio must be in [0, 1), got {min_length_ratio}")
    found = create_line_detector(refine, scale).detect(np.ascontiguousarray(gray_uint8))[0]
    if found is None:
        return np.zeros((0, 4), dtype=np.float32)
    segments = found.reshape(-1, 4).astype(np.float64) + 0.5 * (1.0 / scale - 1.0)
    lengths = segment_lengths(segments)
    height, width = gray_uint8.shape
    keep = lengths > min_length_ratio * math.hypot(height, width)
    order = np.argsort(-lengths[keep], kind="stable")
    return segments[keep][order].astype(np.float32)


def extract_lines(
    rgb_uint8: np.ndarray,
    min_length_ratio: float = 0.1,
    distance: float = 1.0,
    scale: float = 0.8,
    refine: str = "none",
) -> tuple[np.ndarray, np.ndarray]:
    """Line-prior label map: LSD segments longer than a tenth of the diagonal and their pixels.

    Args:
        rgb_uint8: (H, W, 3) uint8 RGB image, numpy or torch, or a float torch (3, H, W) image in
            [0, 1] (:func:`~plnet_plugin.priors.superpixels.as_rgb_uint8`).
        min_length_ratio: keep segments longer than this fraction of the image diagonal.
            Default 0.1 (paper).
        distance: pixels strictly closer than this to a (finite) segment belong to it.
            Default 1.0 (paper).
        scale: LSD working scale. Default 0.8 (OpenCV's default; scale 1, the reference's
            choice, fragments oblique edges into short pieces that the length filter then drops:
            see ``docs/priors.md`` for the measurement).
        refine: LSD refinement, ``"none"`` (default, as the reference), ``"standard"`` or
            ``"advanced"``.

    Returns:
        labels: (H, W) int32, 0 = no line, ``segments[i]`` -> label ``i + 1``; a pixel near
            several segments belongs to the longest. A segment may end up with no pixel (fully
            covered by longer ones); its id is then absent from ``labels`` (ids are not
            renumbered, so ``segments`` and ``labels`` always agree).
        segments: (K, 4) float32 x1, y1, x2, y2 in pixels, longest first.

    Example:
        >>> import numpy as np
        >>> img = np.zeros((288, 384, 3), np.uint8); img[100:, :] = 200
        >>> labels, segments = extract_lines(img)
        >>> segments.shape, np.unique(labels).tolist()
        ((1, 4), [0, 1])
    """
    rgb = as_rgb_uint8(rgb_uint8)
    if not (math.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive finite number, got {distance}")
    segments = detect_segments(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), min_length_ratio, scale, refine)
    labels = rasterize_segments(segments, rgb.shape[0], rgb.shape[1], distance)
    return labels, segments
