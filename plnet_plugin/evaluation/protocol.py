"""How a test set is scored: the evaluation protocols.

Per-image median scaling, a valid ground-truth range and the instance sources of flatness and
straightness (paper, Sec. 4): NYU Depth V2 with PLNet's range (``nyu``) and P²Net's (``nyu-p2net``),
ScanNet depth only (``scannet``), and the synthetic benchmark scored on both the pseudo and the
exact ground-truth instances (``synthetic``). docs/evaluation.md describes each.
"""

from __future__ import annotations

from dataclasses import dataclass

#: (structure kind, result key) of the two structure metrics
STRUCTURE_KINDS = (("plane", "flatness"), ("line", "straightness"))
#: the instance sources of flatness and straightness
LABEL_SOURCES = ("pseudo", "exact")


@dataclass(frozen=True)
class EvalProtocol:
    """How a test set is scored.

    Attributes:
        name: protocol name (a key of :data:`PROTOCOLS`).
        min_depth, max_depth: valid ground truth and clamp of the scaled prediction (metres).
        median_scaling: per-image median scaling (all self-supervised protocols).
        structure_labels: instance sources for flatness / straightness, ``"pseudo"`` and/or
            ``"exact"``; empty: depth only.
        max_gt_deviation: reliability threshold on the ground-truth max deviation (0.3 m).
        clip_instances: score only the instance pixels inside the sample's ``eval_mask`` (the
            Eigen crop on NYU). False (default, the official evaluation): the mask and the valid
            range ``min_depth < gt < max_depth`` select the pixels of the median ratio only and
            every instance is scored whole.
        input_resize: how the test image is resized to the network's input: ``"lanczos"`` (PIL's
            filter on the 8-bit image, as the official NYU and ScanNet evaluations) or
            ``"bilinear"`` (antialiased; the synthetic benchmark's).
    """

    name: str
    min_depth: float = 0.01
    max_depth: float = 10.0
    median_scaling: bool = True
    structure_labels: tuple[str, ...] = ("pseudo",)
    max_gt_deviation: float = 0.3
    clip_instances: bool = False
    input_resize: str = "lanczos"


#: The protocols of the real test sets and of the synthetic benchmark.
PROTOCOLS: dict[str, EvalProtocol] = {
    "nyu": EvalProtocol("nyu"),
    "nyu-p2net": EvalProtocol("nyu-p2net", min_depth=0.1),
    "scannet": EvalProtocol("scannet", min_depth=0.1, structure_labels=()),
    "synthetic": EvalProtocol("synthetic", structure_labels=("pseudo", "exact"), input_resize="bilinear"),
}


def resolve_protocol(protocol: str | EvalProtocol) -> EvalProtocol:
    """The :class:`EvalProtocol` of a name of :data:`PROTOCOLS`, or ``protocol`` itself once checked.

    Raises:
        ValueError: an unknown name, or structure labels outside :data:`LABEL_SOURCES`.
    """
    if isinstance(protocol, EvalProtocol):
        unknown = set(protocol.structure_labels) - set(LABEL_SOURCES)
        if unknown:
            raise ValueError(f"protocol.structure_labels must be among {LABEL_SOURCES}, got {sorted(unknown)}")
        if protocol.input_resize not in ("bilinear", "lanczos"):
            raise ValueError(f"protocol.input_resize must be 'bilinear' or 'lanczos', got {protocol.input_resize!r}")
        return protocol
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {sorted(PROTOCOLS)} or an EvalProtocol, got {protocol!r}")
    return PROTOCOLS[protocol]
