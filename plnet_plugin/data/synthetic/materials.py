"""Procedural surface materials: one parametric albedo model covers paint, planks, tiles, carpet.

A material paints a surface in its own 2-D coordinates ``(s, t)`` (metres along two tangent axes),
so the pattern is glued to the surface and every view of a point sees the same albedo (brightness
constancy, as the photometric loss assumes).  The model is::

    albedo = base * (1 + cell_jitter * h(cell) + cell_tint * h_rgb(cell))   # per plank / tile
                  * (1 + noise_amp * n(s * freq_s, t * freq_t))             # grain, mottling
                  * (1 + fine_amp * n(3 s * freq_s, 3 t * freq_t))          # fine detail
                  * (gap_shade where within ``gap`` of a cell border, else 1)

with cells of ``cell_s`` x ``cell_t`` metres (every other row shifted by ``stagger`` cells), ``h``
a hash of the cell index in [-1, 1] and ``n`` smooth value noise in [-1, 1].  Paint is a single
huge cell with faint noise; planks are long staggered cells with anisotropic grain; tiles are
square cells with grout; carpet is strong fine noise.

>>> import numpy as np, torch
>>> rng = np.random.default_rng(0)
>>> table = material_table([PRESETS["paint"](rng), PRESETS["tiles"](rng)])
>>> noise = noise_table(np.random.default_rng(1))
>>> st = torch.tensor([[0.3, 0.2], [1.0, 2.0]])
>>> albedo(st, torch.tensor([0, 1]), table, noise, salt=torch.tensor([0, 1])).shape
torch.Size([2, 3])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import astuple, dataclass

import numpy as np
import torch

#: side of the noise lattice; a power of two, so wrapping is a bit mask (small enough to stay in cache)
NOISE_SIZE = 128
#: rows of the per-cell hash table (a power of two)
CELL_TABLE = 4096


@dataclass(frozen=True)
class Material:
    """Parameters of the procedural albedo model (see the module docstring); lengths in metres."""

    base: tuple[float, float, float]
    cell_s: float = 1e3
    cell_t: float = 1e3
    stagger: float = 0.0
    gap: float = 0.0
    gap_shade: float = 1.0
    cell_jitter: float = 0.0
    cell_tint: float = 0.0
    noise_amp: float = 0.02
    freq_s: float = 1.0
    freq_t: float = 1.0
    fine_amp: float = 0.0

    def row(self) -> list[float]:
        return [*self.base, *astuple(self)[1:]]



def _colour(rng: np.random.Generator, hue: tuple[float, float, float], spread: float, level: tuple[float, float]):
    scale = rng.uniform(*level)
    return tuple(float(np.clip(c * scale + rng.normal(0, spread), 0.02, 0.98)) for c in hue)


def paint(rng: np.random.Generator) -> Material:
    """Near-uniform wall or ceiling paint: the low-texture case."""
    hues = [(0.92, 0.9, 0.86), (0.85, 0.88, 0.9), (0.9, 0.86, 0.78), (0.8, 0.85, 0.8), (0.95, 0.95, 0.95)]
    base = _colour(rng, hues[rng.integers(len(hues))], 0.02, (0.75, 1.0))
    return Material(base, noise_amp=float(rng.uniform(0.01, 0.03)), freq_s=2.0, freq_t=2.0)


def wood_planks(rng: np.random.Generator) -> Material:
    """Floor boards: long staggered planks with per-plank shade and grain along the plank."""
    base = _colour(rng, (0.62, 0.43, 0.26), 0.04, (0.6, 1.1))
    width = float(rng.uniform(0.12, 0.22))
    return Material(base, cell_s=float(rng.uniform(0.9, 1.6)), cell_t=width, stagger=0.5, gap=0.004,
                    gap_shade=0.55, cell_jitter=0.12, cell_tint=0.03, noise_amp=0.12, freq_s=1.5,
                    freq_t=12.0, fine_amp=0.04)


def tiles(rng: np.random.Generator) -> Material:
    """Square ceramic tiles with grout lines."""
    base = _colour(rng, (0.8, 0.78, 0.74), 0.08, (0.6, 1.0))
    size = float(rng.uniform(0.25, 0.6))
    return Material(base, cell_s=size, cell_t=size, gap=0.006, gap_shade=0.6, cell_jitter=0.06,
                    cell_tint=0.02, noise_amp=0.05, freq_s=6.0, freq_t=6.0, fine_amp=0.03)


def carpet(rng: np.random.Generator) -> Material:
    """Carpet or rug: mottled, strong fine noise."""
    base = _colour(rng, tuple(rng.uniform(0.2, 0.8, 3)), 0.05, (0.6, 1.0))
    return Material(base, noise_amp=0.15, freq_s=4.0, freq_t=4.0, fine_amp=0.12)


def wood_furniture(rng: np.random.Generator) -> Material:
    """Wooden furniture: wide boards with fine grain."""
    base = _colour(rng, (0.55, 0.36, 0.2), 0.05, (0.5, 1.2))
    return Material(base, cell_s=2.0, cell_t=float(rng.uniform(0.15, 0.3)), gap=0.002, gap_shade=0.7,
                    cell_jitter=0.08, noise_amp=0.15, freq_s=2.0, freq_t=12.0, fine_amp=0.05)


def laminate(rng: np.random.Generator) -> Material:
    """Painted or laminated furniture panel: uniform colour, light mottling."""
    base = _colour(rng, tuple(rng.uniform(0.15, 0.95, 3)), 0.03, (0.8, 1.0))
    return Material(base, noise_amp=0.05, freq_s=5.0, freq_t=5.0, fine_amp=0.03)


def fabric(rng: np.random.Generator) -> Material:
    """Upholstery or bed cover: woven look from a fine check plus noise."""
    base = _colour(rng, tuple(rng.uniform(0.2, 0.9, 3)), 0.03, (0.7, 1.0))
    return Material(base, cell_s=0.05, cell_t=0.05, cell_jitter=0.05, noise_amp=0.1, freq_s=8.0,
                    freq_t=8.0, fine_amp=0.08)


def poster(rng: np.random.Generator) -> Material:
    """Poster or painting: bold colour blocks."""
    base = _colour(rng, tuple(rng.uniform(0.2, 0.9, 3)), 0.05, (0.7, 1.0))
    block = float(rng.uniform(0.08, 0.25))
    return Material(base, cell_s=block, cell_t=block * float(rng.uniform(0.5, 2.0)), cell_jitter=0.35,
                    cell_tint=0.3, noise_amp=0.08, freq_s=6.0, freq_t=6.0)


def window(rng: np.random.Generator) -> Material:
    """Bright window panes divided by dark mullions."""
    pane = float(rng.uniform(0.35, 0.6))
    return Material((0.97, 0.98, 1.0), cell_s=pane, cell_t=pane * 1.3, gap=0.03, gap_shade=0.3,
                    cell_jitter=0.02, noise_amp=0.03, freq_s=1.0, freq_t=1.0)


def door(rng: np.random.Generator) -> Material:
    """Door leaf: wood or painted, with panel grooves."""
    inner = wood_furniture(rng) if rng.random() < 0.5 else laminate(rng)
    return Material(inner.base, cell_s=0.4, cell_t=0.65, gap=0.01, gap_shade=0.75, cell_jitter=0.02,
                    noise_amp=inner.noise_amp, freq_s=inner.freq_s, freq_t=inner.freq_t)


def light_panel(rng: np.random.Generator) -> Material:
    """Ceiling light panel: near-white diffuser with a grid of louvres."""
    louvre = float(rng.uniform(0.1, 0.3))
    return Material((0.99, 0.99, 0.97), cell_s=louvre, cell_t=louvre, gap=0.008, gap_shade=0.8, noise_amp=0.01)


def plain(rng: np.random.Generator) -> Material:
    """Smooth curved objects (vases, bins, balls): saturated colour, faint noise."""
    base = _colour(rng, tuple(rng.uniform(0.1, 0.95, 3)), 0.03, (0.8, 1.0))
    return Material(base, noise_amp=0.04, freq_s=4.0, freq_t=4.0)


#: material name -> sampler taking a ``numpy.random.Generator``
PRESETS: dict[str, Callable[[np.random.Generator], Material]] = {
    "paint": paint,
    "wood_planks": wood_planks,
    "tiles": tiles,
    "carpet": carpet,
    "wood_furniture": wood_furniture,
    "laminate": laminate,
    "fabric": fabric,
    "poster": poster,
    "window": window,
    "door": door,
    "light_panel": light_panel,
    "plain": plain,
}


def material_table(materials: list[Material], device: torch.device | str = "cpu") -> torch.Tensor:
    """Stack materials into a (14, M) float32 table, one column per material (parameter rows gather
    into contiguous (14, N) rows)."""
    if not materials:
        raise ValueError("materials must contain at least one Material")
    return torch.tensor([m.row() for m in materials], dtype=torch.float32, device=device).T.contiguous()


@dataclass(frozen=True)
class NoiseTables:
    """Random lattices behind value noise and cell hashes (float32 in [-1, 1]).

    ``corners`` (128 * 128, 4): row ``j * 128 + i`` holds the lattice values at (i, j), (i+1, j),
    (i, j+1), (i+1, j+1), so a value-noise lookup is one row gather; ``cells`` (4096, 4) holds four
    independent hash values per row (luminance jitter and an RGB tint).
    """

    corners: torch.Tensor
    cells: torch.Tensor


def noise_table(rng: np.random.Generator, device: torch.device | str = "cpu") -> NoiseTables:
    """Sample the :class:`NoiseTables` of a scene from ``rng``."""
    lattice = rng.uniform(-1.0, 1.0, size=(NOISE_SIZE, NOISE_SIZE)).astype(np.float32)
    shifted = [np.roll(lattice, (-dj, -di), axis=(0, 1)) for dj, di in ((0, 0), (0, 1), (1, 0), (1, 1))]
    corners = np.stack(shifted, -1).reshape(-1, 4)
    cells = rng.uniform(-1.0, 1.0, size=(CELL_TABLE, 4)).astype(np.float32)
    return NoiseTables(torch.from_numpy(corners).to(device), torch.from_numpy(cells).to(device))


def value_noise(s: torch.Tensor, t: torch.Tensor, tables: NoiseTables) -> torch.Tensor:
    """Smooth value noise in [-1, 1] at lattice coordinates ``(s, t)`` (N,), period 128."""
    s0, t0 = torch.floor(s), torch.floor(t)
    fs, ft = s - s0, t - t0
    fs = fs * fs * (3 - 2 * fs)
    ft = ft * ft * (3 - 2 * ft)
    mask = NOISE_SIZE - 1
    row = ((t0.long() & mask) * NOISE_SIZE) | (s0.long() & mask)
    v = tables.corners.index_select(0, row)
    top = v[:, 0] + (v[:, 1] - v[:, 0]) * fs
    bottom = v[:, 2] + (v[:, 3] - v[:, 2]) * fs
    return top + (bottom - top) * ft


def albedo(
    st: torch.Tensor, material: torch.Tensor, table: torch.Tensor, noise: NoiseTables, salt: torch.Tensor
) -> torch.Tensor:
    """Evaluate the albedo model at surface coordinates.

    Args:
        st: (N, 2) float surface coordinates in metres.
        material: (N,) int64 row of ``table`` for each point.
        table: (14, M) material table from :func:`material_table`.
        noise: :class:`NoiseTables` from :func:`noise_table`.
        salt: (N,) int64 per-surface salt, so equal cell indices on different surfaces differ.

    Returns:
        (N, 3) float32 albedo in [0, 1].
    """
    if st.ndim != 2 or st.shape[1] != 2:
        raise ValueError(f"st must have shape (N, 2), got {tuple(st.shape)}")
    p = table.index_select(1, material)
    base = p[0:3].T
    cell_s, cell_t, stagger, gap, gap_shade, cell_jitter, cell_tint, noise_amp, freq_s, freq_t, fine_amp = p[3:]
    s, t = st[:, 0], st[:, 1]
    row_f = t / cell_t
    row = torch.floor(row_f)
    col_f = s / cell_s + stagger * torch.remainder(row, 2)
    col = torch.floor(col_f)
    border = torch.minimum(col_f - col, col + 1 - col_f) * cell_s
    border = torch.minimum(border, torch.minimum(row_f - row, row + 1 - row_f) * cell_t)
    cell = (col.long() * 92821 + row.long() * 68917 + salt * 7919) & (CELL_TABLE - 1)
    h = noise.cells.index_select(0, cell)
    colour = base * (1 + cell_jitter[:, None] * h[:, 0:1] + cell_tint[:, None] * h[:, 1:4])
    grain = 1 + noise_amp * value_noise(s * freq_s, t * freq_t, noise)
    fine = 1 + fine_amp * value_noise(s * freq_s * 3 + 101.0, t * freq_t * 3 + 57.0, noise)
    shade = torch.where(border < gap, gap_shade, torch.ones_like(gap_shade))
    return (colour * (grain * fine * shade)[:, None]).clamp(0.0, 1.0)
