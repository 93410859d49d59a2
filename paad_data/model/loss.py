"""The PAAD loss (PAAD-MODEL.md, "Loss and recipe"), per sample and averaged over the batch:

    alpha x (sum over the T steps of BCE)  +  LiDAR reconstruction SSE  +  KL(q || N(0, I))

which is the reference's ``(SSE + KL + alpha x sum of BCE) / B``. The reference sets
alpha = 0.01 x (batches per training epoch): 6.21 on the paper's 9,923 balanced rows in
batches of 16. The same loss with the BCE averaged over the steps (``bce_reduction =
"mean"``) needs alpha' = T x alpha (62.1 on the paper's set) for the same gradients.

The reconstruction term is the squared error summed over the 1081 normalised beams (the
Gaussian log-likelihood up to a constant); the KL is summed over the 32 latent dimensions.
Each row's BCE is multiplied by the split's ``weight`` column (1 under paad balance).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import torch
import torch.nn.functional as F  # noqa: N812

from paad_data.model.network import Output

BceReduction = Literal["sum", "mean"]
ALPHA_PER_BATCH = 0.01  # the reference's alpha per training batch of an epoch


def reference_alpha(n_rows: int, batch_size: int) -> float:
    """The reference's alpha: 0.01 x the number of training batches per epoch."""
    return ALPHA_PER_BATCH * math.ceil(n_rows / batch_size)


class LossParts(NamedTuple):
    total: torch.Tensor
    bce: torch.Tensor  # per (datapoint, step), weighted: the same in either reduction
    recon: torch.Tensor
    kl: torch.Tensor


def paad_loss(
    out: Output, labels: torch.Tensor, weight: torch.Tensor, lidar: torch.Tensor, alpha: float,
    *, bce_reduction: BceReduction = "sum",
) -> LossParts:
    """The batch loss; ``weight`` (B,) is the split's per-row weight, ``lidar`` the input
    scan; ``alpha`` weighs the BCE summed over the steps (``sum``) or averaged (``mean``)."""
    logits = out.logits.float()
    per_step = F.binary_cross_entropy_with_logits(logits, labels.float(), reduction="none")
    bce = (per_step.mean(dim=1) * weight.float()).mean()
    steps = logits.shape[1] if bce_reduction == "sum" else 1
    zero = torch.zeros((), device=logits.device)
    recon = kl = zero
    if out.recon is not None and out.mu is not None and out.logvar is not None:
        recon = (out.recon.float() - lidar.float()).pow(2).sum(dim=1).mean()
        mu, logvar = out.mu.float(), out.logvar.float()
        kl = (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()
    return LossParts(alpha * steps * bce + recon + kl, bce, recon, kl)
