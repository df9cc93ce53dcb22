"""``handtrack eval POSES GROUNDTRUTH [--json]``: tracked poses against ground truth."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from .errors import InputError
from .io import read_poses
from .kinematics import hand_length
from .metrics import average_size_mpjpe, evaluate
from .model import HandModel

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``handtrack eval``."""
    parser.add_argument("poses", help="the tracker's poses.json")
    parser.add_argument("groundtruth", help="groundtruth.json (same format)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def run(args: argparse.Namespace) -> int:
    """Compare the frames the two files share and print the metrics."""
    pred = read_poses(args.poses)
    gt = read_poses(args.groundtruth)
    common, ip, ig = np.intersect1d(pred.index, gt.index, return_indices=True)
    if len(common) == 0:
        raise InputError(args.poses, f"no frame index in common with {args.groundtruth}")
    if pred.handedness != gt.handedness:
        problem = f"a {pred.handedness} hand, the ground truth is {gt.handedness}"
        raise InputError(args.poses, problem)
    ev = evaluate(pred.joints3d[ip], gt.joints3d[ig], pred.joints2d[ip], gt.joints2d[ig])
    model = HandModel.default(gt.handedness)
    true_length = hand_length(model, gt.shape)
    floor = average_size_mpjpe(gt.joints3d[ig], true_length, hand_length(model))
    if args.json:
        out = ev.to_dict()
        out["missing_frames"] = int(len(gt.index) - len(common))
        out["true_hand_length_mm"] = true_length
        out["average_size_mpjpe_mm"] = floor
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(ev.table())
        print(f"the true hand is {true_length:.1f} mm long; a perfect tracker taking the "
              f"average hand's size ({hand_length(model):.1f} mm) would score "
              f"{floor:.2f} mm camera-space")
        if len(common) < len(gt.index):
            print(f"{len(gt.index) - len(common)} ground-truth frames have no tracked pose")
    return 0
