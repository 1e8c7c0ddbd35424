"""Time perception per 960x720 frame: classical segmenter and full pose, whole frame vs ROI.

Prints the median time of each stage (ms per frame) and the ROI speed-up, then the U-Net's
CPU inference per frame (untrained weights: the time does not depend on them) on the whole
frame and on the ROI, with 1 torch thread and with torch's default.

    .venv/bin/python benchmarks/bench_vision.py [--repeats 50] [--unet-repeats 5]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cv2
import numpy as np
import torch

from cathlog.vision import ThresholdSegmenter, estimate_pose, extract_centerline, roi_around
from cathlog.vision.synthetic import draw_catheter_frame
from cathlog.vision.unet import UNet, UNetConfig, UNetSegmenter


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls after one warm-up, ms."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def bbox(mask: np.ndarray) -> np.ndarray:
    """The mask cropped to its bounding box, as estimate_pose crops it before thinning."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    return mask[y : y + h, x : x + w]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="timed calls per classical stage")
    parser.add_argument("--unet-repeats", type=int, default=5, help="timed U-Net calls")
    parser.add_argument("--unet-base", type=int, default=16, help="U-Net base channels")
    parser.add_argument("--roi-half", type=int, default=160, help="ROI half side, px")
    args = parser.parse_args()

    s = draw_catheter_frame((720, 960), bend_deg=30.0, noise_sigma=6.0)
    entry = s.centerline_px[0]
    last_tip = s.tip_px + np.array([6.0, -4.0])  # the tip moved a little since the last frame
    roi = roi_around(last_tip, args.roi_half, s.frame.shape)
    seg = ThresholdSegmenter()
    mask = seg(s.frame)
    est_full = estimate_pose(s.frame, segmenter=seg, entry_px=entry)
    est_roi = estimate_pose(s.frame, segmenter=seg, entry_px=entry, last_tip_px=last_tip)
    assert est_full.ok and est_roi.ok, (est_full.failure, est_roi.failure)
    assert est_roi.roi.shape == roi.shape, "the ROI search fell back to the whole frame"

    r = args.repeats
    rows = [
        ("threshold segmenter", median_ms(lambda: seg(s.frame), r),
         median_ms(lambda: seg(s.frame, roi), r)),
        ("centerline (skeleton+BFS+SG)", median_ms(lambda: extract_centerline(bbox(mask)), r),
         median_ms(lambda: extract_centerline(bbox(mask[roi.slices])), r)),
        ("estimate_pose (all)", median_ms(lambda: estimate_pose(s.frame, segmenter=seg,
                                                                entry_px=entry), r),
         median_ms(lambda: estimate_pose(s.frame, segmenter=seg, entry_px=entry,
                                         last_tip_px=last_tip), r)),
    ]  # fmt: skip
    print(f"frame 960x720 uint8, ROI {roi.shape[1]}x{roi.shape[0]} px around the last tip")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} default threads")
    print(f"{'stage':32s} {'full ms':>9s} {'ROI ms':>9s} {'full/ROI':>9s}")
    for name, full_ms, roi_ms in rows:
        print(f"{name:32s} {full_ms:9.2f} {roi_ms:9.2f} {full_ms / roi_ms:8.1f}x")
    print(
        f"pose: tip error full {np.hypot(*(est_full.tip_px - s.tip_px)):.2f} px, "
        f"ROI {np.hypot(*(est_roi.tip_px - s.tip_px)):.2f} px; "
        f"D true {s.bend_offset_px:.2f}, full {est_full.bend_offset_px:.2f}, "
        f"ROI {est_roi.bend_offset_px:.2f} px"
    )

    config = UNetConfig(base_channels=args.unet_base, depth=3)
    unet = UNetSegmenter(UNet(config).eval(), keep_largest=True)
    default_threads = torch.get_num_threads()
    classical_roi_pose = rows[2][2]
    print(f"\nU-Net base_channels={config.base_channels} depth={config.depth}, CPU inference")
    head = f"{'threads':>7s} {'full ms':>9s} {'ROI ms':>9s} {'full/ROI':>9s}"
    print(f"{head} {'ROI vs classical pose':>22s}")
    for threads in sorted({1, default_threads}):
        torch.set_num_threads(threads)
        u_full = median_ms(lambda: unet(s.frame), args.unet_repeats)
        u_roi = median_ms(lambda: unet(s.frame, roi), args.unet_repeats)
        print(
            f"{threads:7d} {u_full:9.1f} {u_roi:9.1f} {u_full / u_roi:8.1f}x "
            f"{u_roi / classical_roi_pose:21.0f}x"
        )
    torch.set_num_threads(default_threads)


if __name__ == "__main__":
    main()
