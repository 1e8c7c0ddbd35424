"""Train the U-Net segmenter on simulator frames; measure perception against the renderer.

The library behind ``cathlog vision train|eval`` (:mod:`cathlog.commands.vision`). It lives
under ``train`` because it joins the simulator (labelled frames, :mod:`cathlog.sim.labelled_frames`)
and perception (:mod:`cathlog.vision.unet`): vision itself knows nothing of the simulator.
:func:`train` renders labelled frames of the built-in phantoms (the paper: 400 originals, made
into 1,000 by brightness augmentation; here the originals are rendered and every training
batch is augmented afresh: brightness, contrast, noise, blur, flips), trains the U-Net on the
CPU and saves the checkpoint with its config, plus ``<checkpoint>.json`` with the whole run's
config and loss curve. :func:`evaluate` measures a segmenter against the renderer's ground truth on
frames of other seeds and noise levels: tip, heading and bend-offset errors, mask IoU,
detection failures and time per frame.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from cathlog.errors import ConfigError
from cathlog.progress import progress as progress_bar
from cathlog.sim.catheter import CatheterConfig
from cathlog.sim.labelled_frames import generate_frames
from cathlog.vision.perception import make_segmenter
from cathlog.vision.pose import estimate_pose
from cathlog.vision.segment import mask_iou
from cathlog.vision.unet import TrainConfig, UNetConfig, train_unet

DEFAULT_CHECKPOINT = "recordings/vision/unet.pt"


@dataclass(frozen=True)
class VisionTrainConfig:
    out: str = DEFAULT_CHECKPOINT  # checkpoint path (.pt); <out>.json gets the run's config
    originals: int = 400  # rendered training frames (the paper's 400 originals)
    steps: int = 1500  # optimiser steps, each on a freshly augmented batch
    batch_size: int = 8  # frames per optimiser step
    crop_px: int = 128  # training crops (the catheter is in most of them)
    base_channels: int = 8  # U-Net width; 8 trains in minutes on one CPU core
    depth: int = 3  # U-Net levels
    seed: int = 0  # the rendered frames' and the training's seed
    overwrite: bool = False  # replace an existing checkpoint

    def __post_init__(self) -> None:
        if not self.out.endswith((".pt", ".pth")):
            raise ConfigError(f"--out must name a .pt checkpoint file, got {self.out!r}")
        if self.originals < 2 or self.steps < 1:
            raise ConfigError("--originals must be >= 2 and --steps >= 1")


@dataclass(frozen=True)
class VisionEvalConfig:
    segmenter: str = "threshold"  # threshold or a U-Net checkpoint path
    frames: int = 200  # held-out frames
    seed: int = 1000  # other seeds than training (train uses 0...)
    noise_scale: float = 1.0  # x the camera's noise, blur and brightness variation
    roi: bool = True  # search around the true previous tip, as in the loop

    def __post_init__(self) -> None:
        if self.frames < 1:
            raise ConfigError(f"--frames must be >= 1, got {self.frames}")
        if self.noise_scale < 0:
            raise ConfigError(f"--noise-scale must be >= 0, got {self.noise_scale}")


def train(config: VisionTrainConfig, progress: bool = True) -> Path:
    """Render the training frames, train, save; returns the checkpoint path."""
    out = Path(config.out)
    if out.exists() and not config.overwrite:
        raise ConfigError(f"checkpoint {out} exists; pass --overwrite or choose another --out")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create its folder ({err})") from err
    t0 = time.perf_counter()
    frames = generate_frames(config.originals, seed=config.seed)
    net = UNetConfig(base_channels=config.base_channels, depth=config.depth)
    schedule = TrainConfig(
        steps=config.steps, batch_size=config.batch_size, crop_px=config.crop_px, seed=config.seed
    )
    if progress:
        print(
            f"cathlog vision train: {config.originals} frames rendered in "
            f"{time.perf_counter() - t0:.1f} s; training {config.steps} steps on the CPU ..."
        )
    t1 = time.perf_counter()
    bar = progress_bar(total=config.steps, desc="vision train", unit="step", disable=not progress)

    def on_step(step: int, loss: float) -> None:
        bar.update(1)
        if step % 10 == 0 or step == config.steps - 1:
            bar.set_postfix(loss=f"{loss:.3f}")

    with bar:
        result = train_unet(
            frames.images,
            frames.catheter_masks,
            config=net,
            train=schedule,
            checkpoint_path=out,
            on_step=on_step,
        )
    seconds = time.perf_counter() - t1
    losses = result.losses
    record = {
        "config": asdict(config),
        "unet": asdict(net),
        "train": asdict(schedule),
        "train_seconds": seconds,
        "loss_first_50": float(np.mean(losses[:50])),
        "loss_last_50": float(np.mean(losses[-50:])),
        "losses": [float(x) for x in losses],
    }
    Path(f"{out}.json").write_text(json.dumps(record, indent=1) + "\n")
    if progress:
        print(
            f"trained in {seconds:.0f} s, loss {record['loss_first_50']:.3f} -> "
            f"{record['loss_last_50']:.3f}; checkpoint {out}"
        )
    return out


def evaluate(config: VisionEvalConfig, progress: bool = True) -> dict[str, float]:
    """Perception accuracy and speed on held-out frames (see the module docstring)."""
    frames = generate_frames(config.frames, seed=config.seed, noise_scale=config.noise_scale)
    segmenter = make_segmenter(config.segmenter)
    bend_px = CatheterConfig().bend_length_mm / 0.1163
    tip, heading, offset, iou, seconds = [], [], [], [], []
    failures = 0
    bar = progress_bar(
        enumerate(frames.images),
        total=len(frames.images),
        desc="vision eval",
        unit="frame",
        disable=not progress,
    )
    for i, image in bar:
        # in the loop the ROI sits around the previous tip: a few px from this one
        last = frames.tip_px[i] + np.array([6.0, -4.0]) if config.roi else None
        t0 = time.perf_counter()
        est = estimate_pose(
            image,
            segmenter=segmenter,
            entry_px=frames.entry_px[i],
            bend_px=bend_px,
            last_tip_px=last,
        )
        seconds.append(time.perf_counter() - t0)
        iou.append(mask_iou(segmenter(image), frames.catheter_masks[i]))
        if not est.ok:
            failures += 1
            continue
        tip.append(float(np.linalg.norm(est.tip_px - frames.tip_px[i])))
        cos = float(np.clip(est.heading @ frames.tip_direction[i], -1.0, 1.0))
        heading.append(float(np.degrees(np.arccos(cos))))
        offset.append(abs(est.bend_offset_px - frames.bend_offset_px[i]))

    def q(values: list[float], p: float) -> float:
        return float(np.percentile(values, p)) if values else float("nan")

    return {
        "frames": config.frames,
        "tip_median_px": q(tip, 50),
        "tip_p95_px": q(tip, 95),
        "heading_median_deg": q(heading, 50),
        "heading_p95_deg": q(heading, 95),
        "offset_median_px": q(offset, 50),
        "offset_p95_px": q(offset, 95),
        "iou_median": q(iou, 50),
        "failure_rate": failures / config.frames,
        "ms_per_frame_median": 1e3 * q(seconds, 50),
    }


def format_eval(config: VisionEvalConfig, m: dict[str, float]) -> list[str]:
    return [
        f"cathlog vision eval: segmenter {config.segmenter}, {config.frames} held-out frames "
        f"(seed {config.seed}, noise x{config.noise_scale}, ROI {'on' if config.roi else 'off'})",
        _row("tip error", m["tip_median_px"], m["tip_p95_px"], "px"),
        _row("heading error", m["heading_median_deg"], m["heading_p95_deg"], "deg"),
        _row("bend offset D", m["offset_median_px"], m["offset_p95_px"], "px"),
        f"  mask IoU         median {m['iou_median']:6.3f}",
        f"  detection failures {m['failure_rate']:.1%}   "
        f"pose time median {m['ms_per_frame_median']:.2f} ms/frame",
    ]


def _row(name: str, median: float, p95: float, unit: str) -> str:
    return f"  {name:16s} median {median:6.2f} {unit:3s}  p95 {p95:6.2f} {unit}"
