"""PAAD, module by module as REFERENCE.md lists them: PathCNN, ImageCNN + ImageFC, the
LiDAR supervised VAE, camera-LiDAR fusion (attention or MLP), FusionFC.

``arch = "paad"`` (the default) is the reference network layer for layer (PAAD-MODEL.md):
a ResNet-18 trunk, ``conv`` (512 to 64, 3x3, stride 2, no activation), a 64-to-32 3x3
convolution with ReLU, 640 to 64; the path branch pools (1, 2), 2, 2 after its three
convolutions. Its state dict converts to and from the authors' layouts
(``paad_data.model.layouts``). The earlier variants keep their names: ``resnet18-1x1``
(ResNet-18, a 1x1 convolution to 32 channels, max pool to 4 x 5) and ``tiny`` (a cheap CNN
with the same 1x1 reduction, for CPU runs and tests); their path branch pools 2, 2 and
then adaptively to 4 x 5.

The network returns logits; ``torch.sigmoid`` of them are the T failure probabilities.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal, NamedTuple

import torch
from torch import nn

from paad_data import names
from paad_data.errors import UsageError
from paad_data.model.augment import Inputs
from paad_data.model.resnet import ResNet18, TinyCNN

Arch = Literal["paad", "resnet18-1x1", "tiny"]
ARCHS: tuple[Arch, ...] = ("paad", "resnet18-1x1", "tiny")
Backbone = Literal["resnet18", "tiny"]  # the trunk of the variants (paad_data.model.device)
MODALITIES = ("camera", "lidar")
FUSIONS = ("attention", "mlp")  # the reference's 2-token attention, or an MLP (ablation)
PATH_VIEWS = ("camera", "bev")  # the path drawn in the camera view, or from above (ablation)
FEATURE = 64  # width of the path, camera and LiDAR features (the fusion tokens)
LATENT = 32
GRID = (4, 5)  # the 32 x 4 x 5 = 640 feature maps of PathCNN and ImageCNN


@dataclass(frozen=True)
class ModelConfig:
    """What decides the network's shape: enough to rebuild it from a checkpoint."""

    arch: Arch = "paad"
    modalities: tuple[str, ...] = MODALITIES
    fusion: Literal["attention", "mlp"] = "attention"
    recon: bool = True
    path_view: Literal["camera", "bev"] = "camera"
    # The fixed part of the image branch (paad: the trunk and ``conv``; the variants: the
    # trunk) gets no gradient. Its BatchNorm layers keep updating their running statistics
    # in training, as in the reference, unless ``bn_frozen`` keeps them in eval mode.
    freeze_backbone: bool = False
    bn_frozen: bool = False
    horizon: int = names.HORIZON

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise UsageError(f"architecture {self.arch!r}: use one of {', '.join(ARCHS)}")
        bad = [m for m in self.modalities if m not in MODALITIES]
        if bad or not self.modalities or len(set(self.modalities)) != len(self.modalities):
            raise UsageError(f"modalities {','.join(self.modalities) or '(none)'}: give "
                             "camera, lidar or camera,lidar (the path is always used)")

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["modalities"] = list(self.modalities)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        values = {**data, "modalities": tuple(data["modalities"])}
        if "backbone" in values:  # a checkpoint from before the paad architecture
            old = values.pop("backbone")
            values["arch"] = "tiny" if old == "tiny" else "resnet18-1x1"
            values.setdefault("bn_frozen", bool(values.get("freeze_backbone", False)))
        return cls(**values)


class PathCNN(nn.Module):
    """3 conv layers (8/16/32 filters, 3x3, stride 2) each followed by max pooling, so the
    128 x 320 path image gives 32 x 4 x 5 = 640; linear to 64.

    ``reference``: the pools are (1, 2), 2, 2, as in the authors' code; otherwise 2, 2 and
    an adaptive pool to 4 x 5 (the earlier variants). The parameters are the same.
    """

    def __init__(self, reference: bool = True) -> None:
        super().__init__()
        first: nn.Module = nn.MaxPool2d((1, 2)) if reference else nn.MaxPool2d(2)
        last: nn.Module = nn.MaxPool2d(2) if reference else nn.AdaptiveMaxPool2d(GRID)
        self.conv = nn.Sequential(
            nn.Conv2d(1, 8, 3, stride=2, padding=1), nn.ReLU(inplace=True), first,
            nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(inplace=True), last,
        )
        self.fc = nn.Sequential(nn.Linear(32 * GRID[0] * GRID[1], FEATURE), nn.ReLU(inplace=True))

    def forward(self, path: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(path).flatten(1))  # type: ignore[no-any-return]


class ReferenceImageCNN(nn.Module):
    """The reference image branch: ResNet-18 trunk (512 x 8 x 10), ``conv`` (512 to 64, 3x3,
    stride 2, padding 1, no activation: 64 x 4 x 5), a 64-to-32 3x3 convolution with ReLU,
    flattened to 640, then ImageFC (640 to 64, ReLU)."""

    def __init__(self) -> None:
        super().__init__()
        self.backbone = ResNet18(classifier=False)
        self.conv = nn.Conv2d(ResNet18.out_channels, 64, 3, stride=2, padding=1)
        self.reduce = nn.Sequential(nn.Conv2d(64, 32, 3, padding=1), nn.ReLU(inplace=True))
        self.fc = nn.Sequential(nn.Linear(32 * GRID[0] * GRID[1], FEATURE), nn.ReLU(inplace=True))

    def fixed(self) -> list[nn.Module]:
        """What ``freeze_backbone`` fixes: the row-following network's trunk and ``conv``."""
        return [self.backbone, self.conv]

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        x = self.reduce(self.conv(self.backbone(image)))
        return self.fc(x.flatten(1))  # type: ignore[no-any-return]


class ImageCNN(nn.Module):
    """The variants' image branch: backbone features reduced to 32 x 4 x 5 = 640 (1x1 conv,
    max pool), then ImageFC."""

    def __init__(self, backbone: Backbone) -> None:
        super().__init__()
        self.backbone: ResNet18 | TinyCNN = ResNet18() if backbone == "resnet18" else TinyCNN()
        self.reduce = nn.Sequential(
            nn.Conv2d(self.backbone.out_channels, 32, 1), nn.ReLU(inplace=True),
            nn.AdaptiveMaxPool2d(GRID),
        )
        self.fc = nn.Sequential(nn.Linear(32 * GRID[0] * GRID[1], FEATURE), nn.ReLU(inplace=True))

    def fixed(self) -> list[nn.Module]:
        """What ``freeze_backbone`` fixes: the backbone."""
        return [self.backbone]

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.fc(self.reduce(self.backbone(image)).flatten(1))  # type: ignore[no-any-return]


class LidarSVAE(nn.Module):
    """Supervised-VAE encoder (one hidden layer of 128, latent 32) and its mirrored decoder.

    The features are [mu, log-variance] (64); the decoder is used in training only.
    """

    def __init__(self, beams: int = names.N_LIDAR_BEAMS) -> None:
        super().__init__()
        self.encoder = nn.Sequential(nn.Linear(beams, 128), nn.ReLU(inplace=True))
        self.mu = nn.Linear(128, LATENT)
        self.logvar = nn.Linear(128, LATENT)
        self.decoder = nn.Sequential(
            nn.Linear(LATENT, 128), nn.ReLU(inplace=True), nn.Linear(128, beams), nn.Sigmoid()
        )

    def forward(self, lidar: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hidden = self.encoder(lidar)
        return self.mu(hidden), self.logvar(hidden)

    def reconstruct(self, mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
        """Decode a sample of q(z | x), drawn with the reparameterisation trick."""
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        return self.decoder(z)  # type: ignore[no-any-return]


class AttentionFusion(nn.Module):
    """Camera and LiDAR features as 2 tokens of 64 through 8-head attention, plus residual."""

    def __init__(self) -> None:
        super().__init__()
        self.attention = nn.MultiheadAttention(FEATURE, 8, batch_first=True)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        mixed, _ = self.attention(tokens, tokens, tokens, need_weights=False)
        out: torch.Tensor = (tokens + mixed).flatten(1)
        return out


class MLPFusion(nn.Module):
    """The MLP ablation: the same residual form, with a linear layer in place of attention."""

    def __init__(self) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(2 * FEATURE, 2 * FEATURE), nn.ReLU(inplace=True))

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        flat = tokens.flatten(1)
        return flat + self.mlp(flat)  # type: ignore[no-any-return]


class Output(NamedTuple):
    logits: torch.Tensor  # (B, T)
    recon: torch.Tensor | None  # (B, beams), training with the reconstruction branch only
    mu: torch.Tensor | None
    logvar: torch.Tensor | None


class PAAD(nn.Module):
    """g(o_t, p_t) -> T failure logits along the planned path."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.path_cnn = PathCNN(reference=config.arch == "paad")
        self.image_cnn: ReferenceImageCNN | ImageCNN | None = None
        if "camera" in config.modalities:
            self.image_cnn = (ReferenceImageCNN() if config.arch == "paad" else
                              ImageCNN("tiny" if config.arch == "tiny" else "resnet18"))
        self.lidar_vae = LidarSVAE() if "lidar" in config.modalities else None
        self.fusion: nn.Module | None = None
        if len(config.modalities) == 2:
            self.fusion = AttentionFusion() if config.fusion == "attention" else MLPFusion()
        width = FEATURE * (1 + len(config.modalities))
        self.fusion_fc = nn.Sequential(
            nn.Linear(width, 128), nn.ReLU(inplace=True), nn.Dropout(0.5),
            nn.Linear(128, config.horizon),
        )
        for part in self.fixed():
            part.requires_grad_(False)

    def fixed(self) -> list[nn.Module]:
        """The modules ``freeze_backbone`` keeps out of training (none when not frozen)."""
        if not self.config.freeze_backbone or self.image_cnn is None:
            return []
        return self.image_cnn.fixed()

    def train(self, mode: bool = True) -> PAAD:
        super().train(mode)
        if self.config.bn_frozen:  # BatchNorm of the fixed part on its running statistics
            for part in self.fixed():
                part.eval()
        return self

    def forward(self, inputs: Inputs) -> Output:
        tokens = []
        mu = logvar = recon = None
        if self.image_cnn is not None:
            tokens.append(self.image_cnn(inputs.image))
        if self.lidar_vae is not None:
            mu, logvar = self.lidar_vae(inputs.lidar)
            tokens.append(torch.cat([mu, logvar], dim=1))
            if self.training and self.config.recon:
                recon = self.lidar_vae.reconstruct(mu, logvar)
        obs = self.fusion(torch.stack(tokens, dim=1)) if self.fusion is not None else tokens[0]
        logits = self.fusion_fc(torch.cat([obs, self.path_cnn(inputs.path)], dim=1))
        return Output(logits, recon, mu, logvar)
