"""Where this process stands among the training processes (torchrun's environment), and
the share of the work each rank and loader worker takes: pure arithmetic, no torch."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from paad_data.errors import TrainingError

ENV_RANK = "RANK"
ENV_WORLD_SIZE = "WORLD_SIZE"
ENV_LOCAL_RANK = "LOCAL_RANK"
_RANK_SEED_STEP = 1_000_003


@dataclass(frozen=True)
class Ranks:
    """This process's place among the training processes (one process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0 writes the run folder (config, checkpoints, metrics, curve) and shows progress."""
        return self.rank == 0


def ranks_from_env(env: Mapping[str, str]) -> Ranks:
    """The ranks torchrun put in ``env``; Ranks() when WORLD_SIZE is absent."""
    if ENV_WORLD_SIZE not in env:
        return Ranks()
    values = {}
    for name in (ENV_RANK, ENV_WORLD_SIZE, ENV_LOCAL_RANK):
        text = env.get(name, "0" if name == ENV_LOCAL_RANK else "")
        try:
            values[name] = int(text)
        except ValueError:
            raise TrainingError(f"environment variable {name}={text!r}: not an integer; run "
                                "under `torchrun --nproc-per-node N paad-data train ...`") from None
    ranks = Ranks(values[ENV_RANK], values[ENV_WORLD_SIZE], values[ENV_LOCAL_RANK])
    if ranks.world_size < 1 or not 0 <= ranks.rank < ranks.world_size or ranks.local_rank < 0:
        raise TrainingError(f"{ENV_RANK}={ranks.rank}, {ENV_WORLD_SIZE}={ranks.world_size}, "
                            f"{ENV_LOCAL_RANK}={ranks.local_rank}: need 0 <= RANK < WORLD_SIZE")
    return ranks


def rank_seed(seed: int, ranks: Ranks) -> int:
    """``seed`` made distinct per rank, so that ranks draw their own dropout masks, noise
    and jitter; rank 0 (and so a single process) keeps ``seed`` itself.

    The step between ranks exceeds any number of epochs (the per-epoch seeds step by 1)
    and stays in the low 32 bits, the only ones torch's CPU generator keeps.
    """
    return seed + ranks.rank * _RANK_SEED_STEP


def unit_slice(ranks: Ranks, worker: int, n_workers: int) -> slice:
    """The chunk units of one loader worker of one rank: every (rank, worker) pair takes a
    disjoint stride of the epoch's (shared, seeded) unit order, and together they take all."""
    part = ranks.rank * n_workers + worker
    return slice(part, None, ranks.world_size * n_workers)


def rank_positions(units: Sequence[npt.NDArray[np.int64]], ranks: Ranks
                   ) -> npt.NDArray[np.int64]:
    """The split rows (positions) this rank scores: those of every world_size-th unit."""
    mine = list(units[ranks.rank :: ranks.world_size])
    return np.concatenate(mine) if mine else np.zeros(0, dtype=np.int64)
