"""``dualdeblur evaluate``: print the figures of a result against a simulated capture's truth.

The figures are :func:`dualdeblur.evaluate.evaluate`'s; this module parses,
calls and prints them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..camera import LENSES
from ..evaluate import ALIGNED_LINES, DEFAULT_BORDER, evaluate
from ..io import atomic_file, claim_output
from ._common import CLIError, DefaultsFormatter

__all__ = ["add_parser", "figure_lines", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``evaluate`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "evaluate",
        help="compare a deblurring result with the truth of a simulated capture",
        description=(
            "Print PSNR and SSIM of each deblurred view against its sharp truth view (and of "
            "the blurred view, for reference, when the capture folder is next to truth/), the "
            "PSNR after the best sub-pixel translation (<= 10 px; blind estimates are defined "
            "up to a global pose), and the depth RMSE (metres) over pixels the source saw "
            "(not disoccluded). With the capture folder next to truth/, also the depth RMSE "
            "of the blurred pair (and of the sharp truth pair: the depth step's own floor), the "
            "PSNR after the best camera rotation and pose, and the reblur residual (the result "
            "blurred with its own MDFs, depth and COR against the input, RMS in grey levels of "
            "255, beside the capture's noise)."
        ),
        formatter_class=DefaultsFormatter,
    )
    p.add_argument(
        "result", type=Path, metavar="OUT", help="result folder written by 'dualdeblur deblur'"
    )
    p.add_argument(
        "--truth",
        type=Path,
        required=True,
        metavar="CAPTURE_DIR/truth",
        help="truth/ folder of the capture written by 'dualdeblur synth'",
    )
    p.add_argument(
        "--border",
        type=int,
        default=DEFAULT_BORDER,
        help="pixels ignored at each image border (replicated-border effects)",
    )
    p.add_argument(
        "--json", type=Path, help="also write the figures to this JSON file (must not exist)"
    )
    p.set_defaults(func=run)
    return p


def figure_lines(fig: dict) -> list[str]:
    """The lines ``dualdeblur evaluate`` prints for the figures ``fig`` of :func:`evaluate`."""
    lines = [
        f"{'view':7s} {'PSNR dB':>8s} {'SSIM':>6s} {'blurred PSNR':>13s} {'blurred SSIM':>13s} "
        f"{'depth RMSE m':>13s} {'aligned PSNR':>13s} {'blurred aligned':>16s}"
    ]
    for k in LENSES:
        r = fig[k]
        lines.append(
            f"{k:7s} {r['psnr']:8.2f} {r['ssim']:6.3f} {r.get('psnr_blurred', np.nan):13.2f} "
            f"{r.get('ssim_blurred', np.nan):13.3f} {r['depth_rmse_m']:13.3f} "
            f"{r['psnr_aligned']:13.2f} {r.get('psnr_aligned_blurred', np.nan):16.2f}"
        )
    lines.append(
        "aligned PSNR: after the best sub-pixel translation (a blind estimate is defined "
        "up to a global pose)"
    )
    for key, label in ALIGNED_LINES:
        if all(key in fig[k] for k in LENSES):
            cells = [
                f"{k} {fig[k][key]:.2f} (blurred {fig[k].get(key + '_blurred', np.nan):.2f})"
                for k in LENSES
            ]
            lines.append(label + ": " + ", ".join(cells))
    if all("depth_psnr_db" in fig[k] for k in LENSES):
        cells = [
            f"{k} {fig[k]['depth_psnr_db']:.2f} dB / {100 * fig[k]['depth_bad_pixel_ratio']:.1f} %"
            for k in LENSES
        ]
        lines.append(
            "depth PSNR (peak: the true depth's range) / bad pixels (off by more than 5 %): "
            + ", ".join(cells)
        )
    lines.append(f"COR error: {fig['cor_error_m']:.3f} m")
    if fig.get("depth_trusted") is False:
        lines.append(
            f"depth check: the result's views were {abs(fig['depth_misregistration_px']):.1f} px "
            "apart across the baseline (result.json: depth_trusted false); its depth may be wrong"
        )
    if "reblur_rms_255" in fig:
        pair = [f"{k} {fig[k]['depth_rmse_blurred_pair_m']:.3f}" for k in LENSES]
        line = "depth RMSE from the blurred pair (m): " + ", ".join(pair)
        if all("depth_rmse_truth_pair_m" in fig[k] for k in LENSES):
            floor = [f"{fig[k]['depth_rmse_truth_pair_m']:.3f}" for k in LENSES]
            line += " (the same depth step on the sharp truth pair: " + ", ".join(floor) + ")"
        lines.append(line)
        w = fig["wide"]
        names = ("depth_rmse_in_field_m", "depth_rmse_extrapolated_m")
        if all(n in w and f"{n}_blurred_pair" in w for n in names):
            lines.append(
                "wide depth RMSE inside the narrow's field / extrapolated outside it (m): "
                f"result {w[names[0]]:.3f} / {w[names[1]]:.3f}, blurred pair "
                f"{w[names[0] + '_blurred_pair']:.3f} / {w[names[1] + '_blurred_pair']:.3f}"
            )
        noise = fig.get("noise_sigma_255")
        floor = fig.get("reblur_rms_truth_255")
        notes = []
        if floor is not None:
            notes.append(f"the truth reblurred the same way: {floor:.2f}")
        if noise is not None:
            notes.append(f"the capture's noise: sigma {noise:.2f}")
        lines.append(
            f"reblur residual (result reblurred with its MDFs, depth and COR vs the input): "
            f"RMS {fig['reblur_rms_255']:.2f} / 255"
            + (f" ({'; '.join(notes)} / 255)" if notes else "")
        )
    return lines


def run(args: argparse.Namespace) -> int:
    """Print the figures of ``args.result`` against ``args.truth`` (and write --json); 0."""
    if args.json is not None and args.json.exists():
        raise CLIError(f"{args.json} already exists; choose another file")
    fig = evaluate(args.result, args.truth, border=args.border)
    if args.json is not None:  # before printing: a closed stdout does not lose it
        with claim_output(args.json):
            if args.json.exists():
                raise CLIError(f"{args.json} already exists; choose another file")
            with atomic_file(args.json) as tmp:
                tmp.write_text(json.dumps(fig, indent=2) + "\n")
    for line in figure_lines(fig):
        print(line)
    return 0
