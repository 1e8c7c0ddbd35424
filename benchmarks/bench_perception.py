"""Perception against the renderer's ground truth, per segmenter and noise level, side by side.

    python benchmarks/bench_perception.py [--frames 200] [--unet CKPT.pt]

Held-out frames (seeds 1000+, other than training's) at the default camera's noise (x1) and
twice it (x2): tip, heading and bend-offset errors, mask IoU, detection failure rate and pose
time per frame, plus the render time of a frame measured in the same run for the ratio.
"""

import argparse
import time

import numpy as np

from cathlog.sim.env import BifurcationNavEnv
from cathlog.train.segmenter import VisionEvalConfig, evaluate


def render_ms(n: int = 100) -> float:
    env = BifurcationNavEnv(obs_mode="privileged")
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0]))
    t0 = time.perf_counter()
    for _ in range(n):
        env.camera.render(env.sim, env._camera_rng)
    return 1e3 * (time.perf_counter() - t0) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--unet", default=None, help="a U-Net checkpoint to measure too")
    args = parser.parse_args()
    segmenters = ["threshold"] + ([args.unet] if args.unet else [])
    render = render_ms()
    print(f"render of one 960x720 frame: {render:.2f} ms")
    header = (
        f"{'segmenter':>12s} {'noise':>5s} {'tip med':>8s} {'tip p95':>8s} {'head p95':>8s} "
        f"{'D med':>6s} {'D p95':>6s} {'IoU':>6s} {'fail':>6s} {'ms':>7s} {'x render':>8s}"
    )
    print(header)
    for seg in segmenters:
        frames = args.frames if seg == "threshold" else max(10, args.frames // 5)
        for k, scale in enumerate((1.0, 2.0)):
            m = evaluate(VisionEvalConfig(seg, frames, seed=1000 + 1000 * k, noise_scale=scale))
            name = "threshold" if seg == "threshold" else "u-net"
            print(
                f"{name:>12s} {scale:5.1f} {m['tip_median_px']:8.2f} {m['tip_p95_px']:8.2f} "
                f"{m['heading_p95_deg']:8.2f} {m['offset_median_px']:6.2f} "
                f"{m['offset_p95_px']:6.2f} {m['iou_median']:6.3f} {m['failure_rate']:6.1%} "
                f"{m['ms_per_frame_median']:7.2f} {m['ms_per_frame_median'] / render:8.1f}"
            )


if __name__ == "__main__":
    main()
