"""From loader batches (uint8 images, LiDAR in metres) to the model's normalised inputs,
on the training device, with the reference's optional colour jitter written in torch.

Normalisation (REFERENCE.md): image with the ImageNet mean and std, LiDAR clipped to
[0, 1.85] m and divided by 1.85 (no return counts as far), path image scaled to [0, 1].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from paad_data import names

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
LIDAR_MAX_M = 1.85


@dataclass(frozen=True)
class Jitter:
    """torchvision-style ColorJitter applied to each image with probability ``p``."""

    brightness: float = 0.5
    contrast: float = 0.25
    saturation: float = 0.25
    hue: float = 0.1
    p: float = 0.5


@dataclass
class Inputs:
    """The model's inputs for a batch: (B,3,240,320), (B,1,128,320), (B,1081)."""

    image: torch.Tensor
    path: torch.Tensor
    lidar: torch.Tensor


KEY_NORMALISED = "normalised"  # present in batches that loader workers normalised already


def normalise_batch(
    batch: dict[str, torch.Tensor], jitter: Jitter | None = None,
    generator: torch.Generator | None = None, *, image_done: bool = False,
) -> dict[str, torch.Tensor]:
    """The batch with its inputs normalised where they are (used in loader workers).

    ``image_done``: the batch's image is already normalised (``normalise_frame``, by the
    loader as it gathered the frames) and is kept as it is; only without jitter."""
    if image_done and jitter is not None:
        raise ValueError("a jittered batch's image is normalised here, after the jitter")
    rest = {k: v for k, v in batch.items() if k != names.ARR_IMAGE} if image_done else batch
    inputs = prepare(rest, torch.device("cpu"), jitter, generator)
    out = dict(batch)
    out[names.ARR_PATH_IMAGE] = inputs.path
    if names.ARR_IMAGE in batch and not image_done:
        out[names.ARR_IMAGE] = inputs.image
    if names.ARR_LIDAR in batch:
        out[names.ARR_LIDAR] = inputs.lidar
    out[KEY_NORMALISED] = torch.ones(1)
    return out


def prepare(
    batch: dict[str, torch.Tensor],
    device: torch.device,
    jitter: Jitter | None = None,
    generator: torch.Generator | None = None,
) -> Inputs:
    """Move a batch to ``device`` and normalise it; images are jittered when ``jitter``.

    A batch normalised by the loader (``KEY_NORMALISED``) is only moved.
    """
    if KEY_NORMALISED in batch:
        n = batch[names.ARR_PATH_IMAGE].shape[0]
        image = batch.get(names.ARR_IMAGE)
        lidar = batch.get(names.ARR_LIDAR)
        return Inputs(
            image=(image if image is not None else torch.zeros((n, 3, 1, 1))).to(device),
            path=batch[names.ARR_PATH_IMAGE].to(device),
            lidar=(lidar if lidar is not None else torch.zeros((n, names.N_LIDAR_BEAMS))
                   ).to(device),
        )
    path = _path_planes(batch[names.ARR_PATH_IMAGE].to(device, non_blocking=True))
    n = path.shape[0]
    if names.ARR_IMAGE in batch:
        raw = batch[names.ARR_IMAGE].to(device, non_blocking=True)
        scale, shift = _scale_shift(device)
        if jitter is not None:
            image = colour_jitter(to_planes(raw), jitter, generator)
            image = image.mul_(scale).sub_(shift)
        else:
            image = to_planes(raw, scale.view(3).tolist(), shift.view(3).tolist())
    else:
        image = torch.zeros((n, 3, 1, 1), device=device)
    if names.ARR_LIDAR in batch:
        lidar = batch[names.ARR_LIDAR].to(device, non_blocking=True).float()
        lidar = torch.nan_to_num(lidar, nan=LIDAR_MAX_M, posinf=LIDAR_MAX_M, neginf=0.0)
        lidar = lidar.clamp_(0.0, LIDAR_MAX_M).mul_(1.0 / LIDAR_MAX_M)
    else:
        lidar = torch.zeros((n, names.N_LIDAR_BEAMS), device=device)
    return Inputs(image=image, path=path, lidar=lidar)


_PATH_SCALE = 1.0 / 255.0


def _path_planes(path: torch.Tensor) -> torch.Tensor:
    """Path images (B,H,W) to (B,1,H,W) float32 in [0, 1]: ``x * float32(1 / 255)``.

    On a CPU a uint8 batch is converted and scaled by numpy (one pass, on the calling
    thread: the same float32 product as torch's, bit for bit, tested on all 256 values).
    torch's elementwise kernel would split a batch this large across its intra-op
    threads, and with the loader's threads each starting such a team beside the
    training's, the cores spend more time waking and spinning those threads than
    multiplying (about 4x the CPU per batch, docs/performance.md)."""
    if path.device.type == "cpu" and path.dtype == torch.uint8:
        planes = np.multiply(path.numpy()[:, None], np.float32(_PATH_SCALE), dtype=np.float32)
        return torch.from_numpy(planes)
    return path.unsqueeze(1) * _PATH_SCALE  # uint8 to float and scaled in one pass


def _scale_shift(device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """The image normalisation ``x * scale - shift`` per channel, (1,3,1,1) float32:
    ``scale = 1 / (255 std)``, ``shift = mean / std`` (ImageNet's)."""
    std = torch.tensor(IMAGENET_STD, device=device).view(1, 3, 1, 1)
    mean = torch.tensor(IMAGENET_MEAN, device=device).view(1, 3, 1, 1)
    return 1.0 / (255.0 * std), mean / std


@functools.cache
def frame_normaliser() -> Callable[[npt.NDArray[np.uint8], npt.NDArray[np.float32]], None]:
    """``normalise(rgb, out)``: one (H,W,3) uint8 RGB frame into a (3,H,W) float32 ``out``,
    normalised as ``prepare`` normalises a batch without jitter on a CPU (the same cv2
    split and per-plane ``addWeighted``, so the same floats, bit for bit, tested). The
    loader's threads normalise each frame as they gather it, while it is in the cache, and
    skip the batch's uint8 copy. Not for forked DataLoader workers (cv2's thread pool)."""
    import cv2

    scale_t, shift_t = _scale_shift(torch.device("cpu"))
    scale, shift = scale_t.view(3).tolist(), shift_t.view(3).tolist()

    def normalise(rgb: npt.NDArray[np.uint8], out: npt.NDArray[np.float32]) -> None:
        for k, plane in enumerate(cv2.split(rgb)):
            cv2.addWeighted(plane, scale[k], plane, 0.0, -shift[k], dst=out[k],
                            dtype=cv2.CV_32F)

    return normalise


def to_planes(raw: torch.Tensor, scale: Sequence[float] = (1.0, 1.0, 1.0),
              shift: Sequence[float] = (0.0, 0.0, 0.0)) -> torch.Tensor:
    """uint8 (B,H,W,3) to float32 (B,3,H,W), each channel ``x * scale[c] - shift[c]``.

    On a CPU, cv2 splits the interleaved channels (the whole batch in one call) and
    converts, scales and shifts each plane in one pass: 4x cheaper than torch's strided
    transpose followed by two float passes. Elsewhere, torch does it on the device.
    Inside DataLoader workers torch does it too: a worker is forked, and cv2's thread pool,
    if the parent had started it (extraction does), can deadlock in a forked child.
    """
    b, h, w, c = raw.shape
    in_worker = torch.utils.data.get_worker_info() is not None
    if (raw.device.type != "cpu" or raw.dtype != torch.uint8 or c != 3 or b * h * w == 0
            or in_worker):
        image = raw.permute(0, 3, 1, 2).contiguous().float()  # transpose the uint8 bytes
        factor = torch.tensor(scale, device=raw.device).view(1, 3, 1, 1)
        offset = torch.tensor(shift, device=raw.device).view(1, 3, 1, 1)
        return image.mul_(factor).sub_(offset)
    import cv2

    planes = cv2.split(np.ascontiguousarray(raw.numpy()).reshape(b * h, w, 3))
    out = np.empty((b, 3, h, w), dtype=np.float32)
    for k, plane in enumerate(planes):
        rows = plane.reshape(b, h, w)
        for i in range(b):
            cv2.addWeighted(rows[i], scale[k], rows[i], 0.0, -shift[k], dst=out[i, k],
                            dtype=cv2.CV_32F)
    return torch.from_numpy(out)


_LUMA = (0.299, 0.587, 0.114)


def _factors(n: int, spread: float, device: torch.device, gen: torch.Generator | None
             ) -> torch.Tensor:
    """torchvision's draw: uniform in [1 - spread, 1 + spread]."""
    return 1.0 - spread + 2.0 * spread * torch.rand(n, device=device, generator=gen)


def jitter_transforms(
    n: int, jitter: Jitter, device: torch.device, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per image: ``(matrix (n,3,3), gain (n,), mean_weight (n,))`` with
    out = gain * matrix @ rgb + mean_weight * grey_mean(image); identity where not applied."""
    gen = generator
    apply = torch.rand(n, device=device, generator=gen) < jitter.p
    b = _factors(n, jitter.brightness, device, gen)
    c = _factors(n, jitter.contrast, device, gen)
    s = _factors(n, jitter.saturation, device, gen)
    theta = (torch.rand(n, device=device, generator=gen) * 2.0 - 1.0) * jitter.hue * 2 * math.pi
    eye = torch.eye(3, device=device).expand(n, 3, 3)
    luma = torch.tensor(_LUMA, device=device).view(1, 1, 3).expand(n, 3, 3)
    saturation = s.view(n, 1, 1) * eye + (1.0 - s).view(n, 1, 1) * luma
    # Hue: a rotation of RGB space about the grey axis (Rodrigues), which keeps greys grey.
    k = torch.full((3,), 1.0 / math.sqrt(3.0), device=device)
    cross = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]],
                         device=device)
    cos, sin = theta.cos().view(n, 1, 1), theta.sin().view(n, 1, 1)
    hue = cos * eye + sin * cross + (1.0 - cos) * torch.outer(k, k)
    matrix = torch.where(apply.view(n, 1, 1), hue @ saturation, eye)
    gain = torch.where(apply, b * c, torch.ones_like(b))
    mean_weight = torch.where(apply, b * (1.0 - c), torch.zeros_like(b))
    return matrix, gain, mean_weight


def colour_jitter(
    image: torch.Tensor, jitter: Jitter, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Jitter brightness, contrast, saturation and hue of a (B,3,H,W) batch in [0, 255].

    Each image is jittered with probability ``jitter.p``, its factors drawn as torchvision's
    ColorJitter draws them. Unlike torchvision, the four steps are applied as one affine
    colour transform (brightness, contrast, saturation, then hue as a rotation about the
    grey axis rather than an HSV shift) with one clamp at the end: one batched matrix
    product instead of four clamped passes and an HSV round trip, 10x cheaper on a CPU.
    """
    n, _, h, w = image.shape
    matrix, gain, mean_weight = jitter_transforms(n, jitter, image.device, generator)
    luma = torch.tensor(_LUMA, device=image.device)
    grey_mean = torch.einsum("bchw,c->b", image, luma) / (h * w)
    flat = image.reshape(n, 3, h * w)
    out = torch.bmm(matrix * gain.view(n, 1, 1), flat)
    out += (mean_weight * grey_mean).view(n, 1, 1)
    return out.clamp_(0.0, 255.0).view(n, 3, h, w)
