"""The paper's supplementary robustness experiment: one outlier on a plane, L_pc vs P²Net's L_ssp.

A 10 x 10 grid of points spanning 1 m x 1 m lies on the plane Z = 2 m (parallel to the camera's
X-Y plane, in front of it). One point (at a corner, or in the middle) is moved along the plane
normal by 0 to 2 m in steps of 0.1 m. For each shift we evaluate

- PLNet's plane consistency L_pc (:class:`plnet_plugin.PlaneConsistency`, raw points, no
  depth normalisation) from 10^6 random 4-point sets, and
- P²Net's superpixel plane loss L_ssp (:class:`plnet_plugin.SuperpixelPlaneLoss`), which fits
  one least-squares plane to all 100 points.

A robust loss grows by the same amount for every step of the outlier: only the sets that contain
the outlier see it. L_ssp's plane fit is pulled by the outlier, so its increments grow with the
shift. Run::

    python examples/robustness_analysis.py --out robustness/

It prints the table, writes ``robustness.json`` and, with matplotlib installed, ``robustness.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

import plnet_plugin as pp

GRID = 10
PLANE_DEPTH = 2.0
OUTLIER_CELLS = {"corner": (0, 0), "middle": (GRID // 2, GRID // 2)}


def grid_with_outlier(cell: tuple[int, int], shift: float) -> torch.Tensor:
    """Points (1, 3, 10, 10) of the grid on Z = PLANE_DEPTH, the point at ``cell`` moved by ``shift`` along Z."""
    coords = torch.linspace(-0.5, 0.5, GRID, dtype=torch.float64)
    y, x = torch.meshgrid(coords, coords, indexing="ij")
    z = torch.full_like(x, PLANE_DEPTH)
    z[cell] += shift
    return torch.stack([x, y, z]).unsqueeze(0)


def losses_for(points: torch.Tensor, num_sets: int, seed: int) -> tuple[float, float]:
    """(L_pc, L_ssp) of one point grid."""
    labels = torch.ones(1, GRID, GRID, dtype=torch.long)
    generator = torch.Generator().manual_seed(seed)
    l_pc = pp.PlaneConsistency(num_sets=num_sets, normalize=False)(points, labels, generator=generator)
    depth = points[:, 2:3]
    rays = points / depth
    l_ssp = pp.SuperpixelPlaneLoss(min_area=GRID * GRID // 2)(depth, rays, labels)
    return float(l_pc), float(l_ssp)


def run(num_sets: int = 10**6, steps: int = 20, step: float = 0.1, seed: int = 0) -> dict:
    """The whole experiment: {position: [{"shift", "L_pc", "dL_pc", "L_ssp", "dL_ssp"}, ...]}.

    The same random sets (same seed) are used at every shift, so the increments of L_pc measure
    the outlier alone.
    """
    results: dict = {"plane_depth_m": PLANE_DEPTH, "grid": GRID, "num_sets": num_sets, "positions": {}}
    for name, cell in OUTLIER_CELLS.items():
        rows = []
        for i in range(steps + 1):
            shift = round(i * step, 10)
            l_pc, l_ssp = losses_for(grid_with_outlier(cell, shift), num_sets, seed)
            previous = rows[-1] if rows else None
            rows.append(
                {
                    "shift": shift,
                    "L_pc": l_pc,
                    "dL_pc": l_pc - previous["L_pc"] if previous else 0.0,
                    "L_ssp": l_ssp,
                    "dL_ssp": l_ssp - previous["L_ssp"] if previous else 0.0,
                }
            )
        results["positions"][name] = rows
    return results


def print_table(results: dict) -> None:
    for name, rows in results["positions"].items():
        print(f"\noutlier at the {name} (plane at Z = {results['plane_depth_m']} m, {results['num_sets']} sets)")
        print(f"{'shift':>6} {'L_pc':>11} {'dL_pc':>11} {'L_ssp':>11} {'dL_ssp':>11}")
        for row in rows:
            print(f"{row['shift']:6.1f} {row['L_pc']:11.3e} {row['dL_pc']:11.3e} {row['L_ssp']:11.3e} {row['dL_ssp']:11.3e}")


def plot(results: dict, path: Path) -> bool:
    """Save L and dL against the shift for both positions; False when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, rows in results["positions"].items():
        shifts = [r["shift"] for r in rows]
        for key, style in (("pc", "-"), ("ssp", "--")):
            axes[0].plot(shifts, [r[f"L_{key}"] for r in rows], style, label=f"L_{key}, {name}")
            axes[1].plot(shifts[1:], [r[f"dL_{key}"] for r in rows[1:]], style, label=f"dL_{key}, {name}")
    for ax, title in zip(axes, ("loss", "increment per 0.1 m step")):
        ax.set_xlabel("outlier shift along the normal (m)")
        ax.set_title(title)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("robustness"), help="output folder")
    parser.add_argument("--num-sets", type=int, default=10**6, help="4-point sets for L_pc (default 10^6)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    results = run(num_sets=args.num_sets, seed=args.seed)
    print_table(results)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "robustness.json").write_text(json.dumps(results, indent=2))
    if plot(results, args.out / "robustness.png"):
        print(f"\nwrote {args.out / 'robustness.json'} and {args.out / 'robustness.png'}")
    else:
        print(f"\nwrote {args.out / 'robustness.json'} (install matplotlib for the plot)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
