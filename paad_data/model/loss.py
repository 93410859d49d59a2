"""The PAAD loss (REFERENCE.md): alpha * weighted BCE + LiDAR reconstruction + KL(q || N(0, I)).

The reconstruction term is the Gaussian negative log-likelihood up to a constant: the squared
error summed over the beams (normalised ranges in [0, 1]); the KL is summed over the latent
dimensions. Both are per scan and averaged over the batch, so they are of the order of ten
nats, while the BCE (averaged over the T steps) is below one: ``DEFAULT_ALPHA`` = 100 lets the
prediction task lead and keeps the reconstruction as the regulariser the paper intends.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F  # noqa: N812

from paad_data.model.network import Output

DEFAULT_ALPHA = 100.0


class LossParts(NamedTuple):
    total: torch.Tensor
    bce: torch.Tensor
    recon: torch.Tensor
    kl: torch.Tensor


def paad_loss(
    out: Output, labels: torch.Tensor, weight: torch.Tensor, lidar: torch.Tensor, alpha: float
) -> LossParts:
    """The batch loss; ``weight`` (B,) is the split's per-row weight, ``lidar`` the input scan."""
    logits = out.logits.float()
    per_row = F.binary_cross_entropy_with_logits(logits, labels.float(), reduction="none")
    bce = (per_row.mean(dim=1) * weight.float()).mean()
    zero = torch.zeros((), device=logits.device)
    recon = kl = zero
    if out.recon is not None and out.mu is not None and out.logvar is not None:
        recon = (out.recon.float() - lidar.float()).pow(2).sum(dim=1).mean()
        mu, logvar = out.mu.float(), out.logvar.float()
        kl = (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()
    return LossParts(alpha * bce + recon + kl, bce, recon, kl)
