"""A small U-Net catheter segmenter: model, training, checkpoints and inference.

The paper segments the catheter with a U-Net trained on 1,000 brightness-augmented images;
here the project trains its own on frames it renders (nothing is downloaded). Training takes
arrays of frames and masks, augments brightness, contrast, noise and blur, and saves a
checkpoint: ``torch.save`` of ``{"format": "cathlog.unet/1", "config": {...},
"state_dict": {...}, "train": {...}}``. :class:`UNetSegmenter` has the call signature of every
segmenter, ``(frame, roi=None) -> (H, W) bool``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from cathlog.errors import CheckpointError, ConfigError
from cathlog.vision.segment import Roi, keep_catheter_component, segment_in

CHECKPOINT_FORMAT = "cathlog.unet/1"


@dataclass(frozen=True)
class UNetConfig:
    """The network's shape; saved in every checkpoint and checked on load.

    Attributes:
        base_channels: channels of the first level; doubled at each level down.
        depth: number of 2x down-samplings (inputs are padded to a multiple of 2**depth px).
    """

    base_channels: int = 16
    depth: int = 3

    def __post_init__(self) -> None:
        if self.base_channels < 1 or self.depth < 1:
            raise ConfigError(
                f"UNetConfig needs base_channels >= 1 and depth >= 1, got {self.base_channels}, "
                f"{self.depth}"
            )


@dataclass(frozen=True)
class TrainConfig:
    """How :func:`train_unet` trains.

    Attributes:
        steps: optimiser steps.
        batch_size: crops per step.
        lr: Adam learning rate.
        crop_px: side of the square training crops, px (None: whole frames, which must then
            be a multiple of 2**depth).
        positive_fraction: share of crops centred on a catheter pixel, so the thin catheter
            is not drowned by background.
        brightness: largest added brightness offset, gray levels (uniform in +-).
        contrast: largest relative contrast change (gain uniform in 1 +- contrast).
        noise_sigma: largest Gaussian noise standard deviation, gray levels.
        blur_prob: probability of a Gaussian blur of sigma uniform in [0.3, blur_sigma_px].
        blur_sigma_px: largest blur sigma, px.
        flips: random flips and transposes (the catheter may run any way).
        seed: seed of the weights' initialisation, crops and augmentation.
        threads: torch CPU threads while training (1: the fastest on these 2-core machines,
            and parallel runs do not fight).
        device: torch device.
    """

    steps: int = 2000
    batch_size: int = 8
    lr: float = 2e-3
    crop_px: int | None = 128
    positive_fraction: float = 0.7
    brightness: float = 30.0
    contrast: float = 0.25
    noise_sigma: float = 8.0
    blur_prob: float = 0.5
    blur_sigma_px: float = 1.2
    flips: bool = True
    seed: int = 0
    threads: int = 1
    device: str = "cpu"


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    """U-Net: (B, 1, H, W) gray in [0, 1] -> (B, 1, H, W) catheter logits.

    H and W must be multiples of ``2**config.depth``; :func:`predict_proba` pads for you.
    """

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or UNetConfig()
        c = [self.config.base_channels * 2**i for i in range(self.config.depth + 1)]
        self.down = nn.ModuleList(
            [_block(1, c[0])] + [_block(c[i], c[i + 1]) for i in range(len(c) - 1)]
        )
        self.up = nn.ModuleList(
            [nn.ConvTranspose2d(c[i + 1], c[i], 2, stride=2) for i in reversed(range(len(c) - 1))]
        )
        self.merge = nn.ModuleList([_block(2 * c[i], c[i]) for i in reversed(range(len(c) - 1))])
        self.head = nn.Conv2d(c[0], 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x - 0.5  # centre the input: gray/255 is all positive
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        x = skips.pop()
        for up, merge in zip(self.up, self.merge, strict=True):
            x = merge(torch.cat([up(x), skips.pop()], dim=1))
        return self.head(x)


# --- training ----------------------------------------------------------------------------


def _check_training_arrays(frames: np.ndarray, masks: np.ndarray) -> None:
    if frames.ndim != 3 or frames.dtype != np.uint8:
        raise ConfigError(
            f"frames must be (N, H, W) uint8, got shape {frames.shape} dtype {frames.dtype}"
        )
    if masks.shape != frames.shape:
        raise ConfigError(f"masks must match frames' shape {frames.shape}, got {masks.shape}")
    if len(frames) == 0:
        raise ConfigError("train_unet needs at least one frame, got 0")


def _sample_batch(
    frames: np.ndarray,
    masks: np.ndarray,
    train: TrainConfig,
    rng: np.random.Generator,
    multiple: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(B, S, S) uint8 crops and (B, S, S) bool masks, some centred on catheter pixels."""
    n, h, w = frames.shape
    s = train.crop_px
    if s is None:
        if h % multiple or w % multiple:
            raise ConfigError(
                f"with crop_px=None frames must be a multiple of {multiple} px, got {h}x{w}; "
                f"set TrainConfig.crop_px"
            )
        idx = rng.integers(0, n, train.batch_size)
        return frames[idx], masks[idx]
    if s % multiple or s > min(h, w):
        raise ConfigError(
            f"TrainConfig.crop_px must be a multiple of {multiple} px and <= the frame size "
            f"{h}x{w}, got {s}"
        )
    xs, ys = [], []
    for _ in range(train.batch_size):
        i = int(rng.integers(0, n))
        on = np.argwhere(masks[i]) if rng.random() < train.positive_fraction else None
        if on is not None and len(on):
            r, c = on[rng.integers(0, len(on))] + rng.integers(-s // 4, s // 4 + 1, 2)
            r0, c0 = int(np.clip(r - s // 2, 0, h - s)), int(np.clip(c - s // 2, 0, w - s))
        else:
            r0, c0 = int(rng.integers(0, h - s + 1)), int(rng.integers(0, w - s + 1))
        xs.append(frames[i, r0 : r0 + s, c0 : c0 + s])
        ys.append(masks[i, r0 : r0 + s, c0 : c0 + s])
    return np.stack(xs), np.stack(ys)


def _gaussian_kernel(sigma: float) -> torch.Tensor:
    r = max(1, int(np.ceil(2.5 * sigma)))
    t = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-0.5 * (t / sigma) ** 2)
    return k / k.sum()


def augment(
    x: torch.Tensor, y: torch.Tensor, train: TrainConfig, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Brightness, contrast, blur, noise and flips on a (B, 1, S, S) batch in [0, 1].

    The masks ``y`` (B, 1, S, S) follow the geometric changes only.
    """
    b = x.shape[0]

    def uniform(lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(b, 1, 1, 1, generator=gen, device=x.device)

    gain = uniform(1.0 - train.contrast, 1.0 + train.contrast)
    offset = uniform(-train.brightness, train.brightness) / 255.0
    x = (x - 0.5) * gain + 0.5 + offset
    blur = torch.rand(b, generator=gen) < train.blur_prob
    for i in torch.nonzero(blur).flatten().tolist():
        sigma = 0.3 + (train.blur_sigma_px - 0.3) * float(torch.rand(1, generator=gen))
        k = _gaussian_kernel(max(sigma, 0.3)).to(x.device)
        r = len(k) // 2
        xi = F.pad(x[i : i + 1], (r, r, r, r), mode="replicate")
        xi = F.conv2d(xi, k.view(1, 1, 1, -1))
        x[i : i + 1] = F.conv2d(xi, k.view(1, 1, -1, 1))
    sigma_n = uniform(0.0, train.noise_sigma) / 255.0
    x = x + sigma_n * torch.randn(x.shape, generator=gen, device=x.device)
    if train.flips:
        flip = torch.rand(3, generator=gen) < 0.5
        dims = [d for d, f in zip((2, 3), flip[:2].tolist(), strict=True) if f]
        if dims:
            x, y = x.flip(dims), y.flip(dims)
        if bool(flip[2]):
            x, y = x.transpose(2, 3), y.transpose(2, 3)
    return x.clamp(0.0, 1.0), y


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy plus soft Dice: Dice keeps the thin catheter from being ignored."""
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits)
    inter = (p * target).sum(dim=(1, 2, 3))
    dice = 1.0 - (2.0 * inter + 1.0) / (p.sum(dim=(1, 2, 3)) + target.sum(dim=(1, 2, 3)) + 1.0)
    return bce + dice.mean()


@dataclass(frozen=True, eq=False)
class TrainResult:
    """What :func:`train_unet` returns.

    Attributes:
        model: the trained :class:`UNet`, in eval mode, on the CPU.
        losses: (steps,) training loss per step.
        checkpoint_path: where the checkpoint was saved, or None.
    """

    model: UNet
    losses: np.ndarray
    checkpoint_path: Path | None


def train_unet(
    frames: np.ndarray,
    masks: np.ndarray,
    *,
    config: UNetConfig | None = None,
    train: TrainConfig | None = None,
    checkpoint_path: str | Path | None = None,
    on_step: Callable[[int, float], None] | None = None,
) -> TrainResult:
    """Train a :class:`UNet` on frames and their catheter masks.

    Args:
        frames: (N, H, W) uint8 camera frames.
        masks: (N, H, W) bool catheter masks.
        config: the network's shape.
        train: the training schedule and augmentation.
        checkpoint_path: where to save the checkpoint (see :func:`save_checkpoint`), or None.
        on_step: called after every optimiser step with (step index, loss), e.g. to show
            progress; it must not touch torch's random state.

    Returns:
        A :class:`TrainResult`.
    """
    config = config or UNetConfig()
    train = train or TrainConfig()
    frames = np.asarray(frames)
    masks = np.asarray(masks, dtype=bool)
    _check_training_arrays(frames, masks)
    multiple = 2**config.depth
    threads = torch.get_num_threads()
    torch.set_num_threads(train.threads)
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(train.seed)
            model = UNet(config).to(train.device)
        rng = np.random.default_rng(train.seed)
        gen = torch.Generator().manual_seed(train.seed)
        opt = torch.optim.Adam(model.parameters(), lr=train.lr)
        losses = np.zeros(train.steps)
        model.train()
        for step in range(train.steps):
            xb, yb = _sample_batch(frames, masks, train, rng, multiple)
            x = torch.from_numpy(xb).float().unsqueeze(1).div_(255.0)
            y = torch.from_numpy(yb).float().unsqueeze(1)
            x, y = augment(x, y, train, gen)
            loss = segmentation_loss(model(x.to(train.device)), y.to(train.device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses[step] = loss.item()
            if on_step is not None:
                on_step(step, float(losses[step]))
        model = model.cpu().eval()
    finally:
        torch.set_num_threads(threads)
    path = None
    if checkpoint_path is not None:
        path = save_checkpoint(checkpoint_path, model, train=train)
    return TrainResult(model, losses, path)


# --- checkpoints -------------------------------------------------------------------------


def save_checkpoint(path: str | Path, model: UNet, *, train: TrainConfig | None = None) -> Path:
    """Save ``model`` with its config (and the training config, if given) to ``path``.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "config": asdict(model.config),
        "state_dict": model.state_dict(),
        "train": asdict(train) if train is not None else None,
    }
    torch.save(payload, path)
    return path


def _config_from(path: Path, raw: object) -> UNetConfig:
    names = {f.name for f in fields(UNetConfig)}
    if not isinstance(raw, Mapping) or set(raw) != names:
        got = sorted(raw) if isinstance(raw, Mapping) else type(raw).__name__
        raise CheckpointError(
            f"{path}: checkpoint config has fields {got}, expected {sorted(names)}; "
            f"it was written by another version of the U-Net, retrain it"
        )
    try:
        return UNetConfig(**raw)
    except (TypeError, ConfigError) as exc:
        raise CheckpointError(f"{path}: invalid U-Net config {dict(raw)}: {exc}") from exc


def _state_mismatch(model: nn.Module, state: Mapping[str, torch.Tensor]) -> str:
    """'' when ``state`` fits ``model`` exactly, else a description of what does not."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [
        f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
        for k in own
        if k in state
        and hasattr(state[k], "shape")
        and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    parts = []
    if missing:
        parts.append(f"missing {len(missing)} tensors (e.g. {missing[:3]})")
    if unexpected:
        parts.append(f"unexpected {len(unexpected)} tensors (e.g. {unexpected[:3]})")
    if shapes:
        parts.append(f"{len(shapes)} shape mismatches (e.g. {shapes[:3]})")
    return "; ".join(parts)


def load_unet(path: str | Path, *, expected: UNetConfig | None = None, device: str = "cpu") -> UNet:
    """Load a U-Net checkpoint written by :func:`save_checkpoint`, in eval mode.

    Args:
        path: the checkpoint file.
        expected: when given, the config the checkpoint must have (e.g. what a pipeline was
            built for); any differing field is an error.
        device: torch device to load onto.

    Raises:
        CheckpointError: the file is missing, not a torch file, of another format, its config
            differs from ``expected``, or its tensors do not fit the model its config builds;
            the message names the file and what mismatched.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such U-Net checkpoint file")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises pickle, zip and runtime errors alike
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({exc})") from exc
    fmt = payload.get("format") if isinstance(payload, Mapping) else None
    if fmt != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{path}: checkpoint format is {fmt!r}, expected {CHECKPOINT_FORMAT!r}; "
            f"save U-Nets with cathlog.vision.unet.save_checkpoint"
        )
    config = _config_from(path, payload.get("config"))
    if expected is not None and config != expected:
        diff = ", ".join(
            f"{f.name}={getattr(config, f.name)!r} (expected {getattr(expected, f.name)!r})"
            for f in fields(UNetConfig)
            if getattr(config, f.name) != getattr(expected, f.name)
        )
        raise CheckpointError(f"{path}: checkpoint config does not match: {diff}")
    model = UNet(config)
    state = payload.get("state_dict")
    if not isinstance(state, Mapping):
        raise CheckpointError(f"{path}: checkpoint has no state_dict")
    problem = _state_mismatch(model, state)
    if problem:
        raise CheckpointError(
            f"{path}: weights do not fit a U-Net with config {asdict(config)}: {problem}"
        )
    model.load_state_dict(state)
    return model.to(device).eval()


# --- inference ---------------------------------------------------------------------------


def predict_proba(model: UNet, image: np.ndarray) -> np.ndarray:
    """Catheter probability per pixel of an (h, w) uint8 image, (h, w) float32 in [0, 1].

    The image is padded (reflecting) to a multiple of ``2**depth`` px and the padding cut off.
    """
    m = 2**model.config.depth
    h, w = image.shape
    ph, pw = (-h) % m, (-w) % m
    device = next(model.parameters()).device
    x = torch.from_numpy(np.ascontiguousarray(image)).float().div_(255.0)[None, None]
    mode = "reflect" if ph < h and pw < w else "replicate"
    x = F.pad(x, (0, pw, 0, ph), mode=mode).to(device)
    with torch.inference_mode():
        p = torch.sigmoid(model(x))[0, 0, :h, :w]
    return p.cpu().numpy()


class UNetSegmenter:
    """A U-Net as a segmenter: ``(frame, roi=None) -> (H, W) bool`` like the classical one.

    The probability map is thresholded and, like the classical segmenter, only the largest
    elongated component is kept (the paper cleans the U-Net's mask before fitting).

    Args:
        model: a :class:`UNet`, or the path of a checkpoint to load.
        threshold: probability above which a pixel is catheter.
        keep_largest: keep only the largest elongated component.
        min_area_px: smallest component kept, px.
        device: torch device when loading from a path.
    """

    def __init__(
        self,
        model: UNet | str | Path,
        *,
        threshold: float = 0.5,
        keep_largest: bool = True,
        min_area_px: int = 80,
        device: str = "cpu",
    ) -> None:
        self.model = load_unet(model, device=device) if isinstance(model, (str, Path)) else model
        self.model.eval()
        self.threshold = threshold
        self.keep_largest = keep_largest
        self.min_area_px = min_area_px

    def __call__(self, frame: np.ndarray, roi: Roi | None = None) -> np.ndarray:
        """Segment ``frame`` (H, W) uint8 (inside ``roi`` if given) into an (H, W) bool mask."""
        return segment_in(frame, roi, self._segment_crop, min_side_px=2)

    def _segment_crop(self, crop: np.ndarray) -> np.ndarray:
        binary = predict_proba(self.model, crop) > self.threshold
        if self.keep_largest:
            binary = keep_catheter_component(binary.astype(np.uint8), min_area_px=self.min_area_px)
        return binary
