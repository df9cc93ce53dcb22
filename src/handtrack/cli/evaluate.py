"""``handtrack eval POSES GROUNDTRUTH [--json]``: tracked poses against ground truth."""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import InputError

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack eval``."""
    parser.add_argument("poses", help="the tracker's poses.json")
    parser.add_argument("groundtruth", help="groundtruth.json (same format)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    """Compare the frames the two files share and print the metrics."""
    from ..evaluate import compare_poses
    from ..io import read_poses

    pred = read_poses(args.poses)
    gt = read_poses(args.groundtruth)
    try:
        cmp = compare_poses(pred, gt, gt_name=str(args.groundtruth))
    except ValueError as err:
        raise InputError(args.poses, str(err)) from None
    if args.json:
        json.dump(cmp.to_dict(), sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(cmp.evaluation.table())
        print(f"the true hand is {cmp.true_hand_length_mm:.1f} mm long; a perfect tracker "
              f"taking the average hand's size ({cmp.average_hand_length_mm:.1f} mm) would "
              f"score {cmp.average_size_mpjpe_mm:.2f} mm camera-space")
        if cmp.missing_frames:
            print(f"{cmp.missing_frames} ground-truth frames have no tracked pose")
    return 0
