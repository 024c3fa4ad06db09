#!/usr/bin/env python3
"""Check a COCO keypoints file written by `dihgen` (shard::coco::export_coco) with pycocotools.

Usage: check_coco.py FILE [--images N] [--annotations N]

1. Loads FILE with pycocotools' COCO and checks its structure: one "person" category with the
   17 DIH keypoints and a 16-limb 1-based skeleton; per annotation 17 (x, y, v) triples with
   v in {0, 1, 2}, x = y = 0 where v = 0, num_keypoints = #(v > 0), a positive bbox inside the
   image and a positive area; optionally the image and annotation counts.
2. Runs COCOeval (iouType "keypoints") of the ground truth against itself as detections
   (score 1): keypoint AP must be 1.0.
3. Runs it again with every detection's keypoints moved by half its bbox size: AP must drop
   below 0.5, which shows that step 2 measured something.

OKS sigmas: COCO's per-keypoint sigmas do not fit DIH's keypoint set one to one, so each DIH
keypoint takes the sigma of its nearest COCO counterpart: Neck the shoulders' 0.079, Head the
nose's 0.026, HeadTop the ears' 0.035, hips 0.107, knees 0.087, ankles 0.089, shoulders 0.079,
elbows 0.072, wrists 0.062, eyes 0.025.

Prints one JSON line with the counts and APs; exits non-zero with a message on any failure.
"""

import argparse
import contextlib
import copy
import io
import json
import sys

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

KEYPOINTS = [
    "Neck", "Head", "HeadTop", "LeftHip", "LeftKnee", "LeftAnkle", "LeftShoulder",
    "LeftElbow", "LeftWrist", "RightHip", "RightKnee", "RightAnkle", "RightShoulder",
    "RightElbow", "RightWrist", "LeftEye", "RightEye",
]

# Sigma of the nearest COCO keypoint, in KEYPOINTS order (see the module docstring).
SIGMAS = np.array([
    0.079, 0.026, 0.035,  # Neck, Head, HeadTop
    0.107, 0.087, 0.089,  # LeftHip, LeftKnee, LeftAnkle
    0.079, 0.072, 0.062,  # LeftShoulder, LeftElbow, LeftWrist
    0.107, 0.087, 0.089,  # RightHip, RightKnee, RightAnkle
    0.079, 0.072, 0.062,  # RightShoulder, RightElbow, RightWrist
    0.025, 0.025,         # LeftEye, RightEye
])


class CheckError(Exception):
    pass


def check(cond, msg):
    if not cond:
        raise CheckError(msg)


def check_structure(coco, path):
    cats = coco.loadCats(coco.getCatIds())
    check(len(cats) == 1, f"{path}: expected 1 category, found {len(cats)}")
    cat = cats[0]
    check(cat["id"] == 1 and cat["name"] == "person",
          f"{path}: category is {cat['id']}/{cat['name']!r}, expected 1/'person'")
    check(cat["keypoints"] == KEYPOINTS, f"{path}: category keypoints are {cat['keypoints']}")
    skeleton = cat["skeleton"]
    check(len(skeleton) == 16 and all(1 <= a <= 17 and 1 <= b <= 17 for a, b in skeleton),
          f"{path}: skeleton must be 16 1-based keypoint pairs, got {skeleton}")
    for ann in coco.dataset["annotations"]:
        where = f"{path}: annotation {ann['id']}"
        check(ann["image_id"] in coco.imgs, f"{where}: unknown image_id {ann['image_id']}")
        img = coco.imgs[ann["image_id"]]
        kps = ann["keypoints"]
        check(len(kps) == 51, f"{where}: {len(kps)} keypoint values, expected 51")
        vis = kps[2::3]
        check(all(v in (0, 1, 2) for v in vis), f"{where}: visibilities {vis}")
        for j, v in enumerate(vis):
            if v == 0:
                check(kps[3 * j] == 0 and kps[3 * j + 1] == 0,
                      f"{where}: keypoint {KEYPOINTS[j]} has v = 0 but x, y != 0")
        check(ann["num_keypoints"] == sum(v > 0 for v in vis),
              f"{where}: num_keypoints {ann['num_keypoints']} != {sum(v > 0 for v in vis)}")
        x, y, w, h = ann["bbox"]
        check(w > 0 and h > 0 and x >= 0 and y >= 0
              and x + w <= img["width"] and y + h <= img["height"],
              f"{where}: bbox {ann['bbox']} is empty or outside the "
              f"{img['width']}x{img['height']} image")
        check(0 < ann["area"] <= w * h, f"{where}: area {ann['area']} outside (0, {w * h}]")
        check(ann["iscrowd"] == 0 and ann["category_id"] == 1,
              f"{where}: iscrowd/category_id {ann['iscrowd']}/{ann['category_id']}")


def keypoint_ap(coco, detections):
    with contextlib.redirect_stdout(io.StringIO()):
        res = coco.loadRes(detections)
        ev = COCOeval(coco, res, iouType="keypoints")
        ev.params.kpt_oks_sigmas = SIGMAS
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(ev.stats[0])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file")
    parser.add_argument("--images", type=int)
    parser.add_argument("--annotations", type=int)
    args = parser.parse_args()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            coco = COCO(args.file)
        n_img, n_ann = len(coco.dataset["images"]), len(coco.dataset["annotations"])
        if args.images is not None:
            check(n_img == args.images, f"{args.file}: {n_img} images, expected {args.images}")
        if args.annotations is not None:
            check(n_ann == args.annotations,
                  f"{args.file}: {n_ann} annotations, expected {args.annotations}")
        check_structure(coco, args.file)
        labelled = [a for a in coco.dataset["annotations"] if a["num_keypoints"] > 0]
        check(labelled, f"{args.file}: no annotation has labelled keypoints")
        dets = [{"image_id": a["image_id"], "category_id": 1, "keypoints": list(a["keypoints"]),
                 "score": 1.0} for a in labelled]
        ap = keypoint_ap(coco, copy.deepcopy(dets))
        check(abs(ap - 1.0) < 1e-9, f"{args.file}: keypoint AP of ground truth vs itself is {ap}")
        moved = []
        for det, ann in zip(dets, labelled):
            k = list(det["keypoints"])
            for j in range(17):
                if k[3 * j + 2] > 0:
                    k[3 * j] += 0.5 * ann["bbox"][2]
                    k[3 * j + 1] += 0.5 * ann["bbox"][3]
            moved.append(dict(det, keypoints=k))
        ap_moved = keypoint_ap(coco, moved)
        check(ap_moved < 0.5, f"{args.file}: AP with displaced keypoints is {ap_moved}, "
                              "expected < 0.5 (evaluation is not discriminating)")
    except CheckError as e:
        print(f"check_coco: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"images": n_img, "annotations": n_ann, "ap": ap, "ap_displaced": ap_moved}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
