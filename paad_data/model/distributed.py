"""Training under ``torchrun``: one process per rank, DistributedDataParallel, each rank on
its share of the chunks, the eval predictions gathered so PR-AUC covers the whole split.

torchrun sets RANK, WORLD_SIZE and LOCAL_RANK (with MASTER_ADDR and MASTER_PORT); without
them every function here is the identity of a single process and training runs unchanged.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import torch

from paad_data.errors import TrainingError

if TYPE_CHECKING:
    from paad_data.model.data import ChunkStream, SplitRows

log = logging.getLogger(__name__)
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


def start(device: torch.device, env: Mapping[str, str] | None = None
          ) -> tuple[Ranks, torch.device]:
    """Join the process group when run under torchrun (gloo on CPU, nccl on CUDA).

    Returns the ranks and the device this rank trains on (``cuda:LOCAL_RANK`` on GPUs).
    """
    ranks = ranks_from_env(os.environ if env is None else env)
    if not ranks.distributed:
        return ranks, device
    import torch.distributed as dist

    if device.type == "cuda":
        if ranks.local_rank >= torch.cuda.device_count():
            raise TrainingError(f"LOCAL_RANK={ranks.local_rank}: only "
                                f"{torch.cuda.device_count()} GPU(s) visible; lower "
                                "--nproc-per-node")
        device = torch.device("cuda", ranks.local_rank)
        torch.cuda.set_device(device)
    backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend, rank=ranks.rank, world_size=ranks.world_size)
    log.info("rank %d of %d (%s on %s)", ranks.rank, ranks.world_size, backend, device)
    return ranks, device


def stop(ranks: Ranks) -> None:
    """Leave the process group (after the last collective)."""
    if ranks.distributed:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


def wrap(model: torch.nn.Module, ranks: Ranks, device: torch.device) -> torch.nn.Module:
    """The model that takes the training steps: DDP (gradients averaged) when distributed."""
    if not ranks.distributed:
        return model
    from torch.nn.parallel import DistributedDataParallel

    ids = [device.index] if device.type == "cuda" else None
    return DistributedDataParallel(model, device_ids=ids)


@contextlib.contextmanager
def uneven(model: torch.nn.Module) -> Iterator[None]:
    """Let ranks with fewer batches finish early: the chunks do not split evenly."""
    from torch.nn.parallel import DistributedDataParallel

    if not isinstance(model, DistributedDataParallel):
        yield
        return
    with model.join():
        yield


def sum_across(values: torch.Tensor, ranks: Ranks) -> torch.Tensor:
    """``values`` summed over every rank (a copy; the identity for one process)."""
    if not ranks.distributed:
        return values
    import torch.distributed as dist

    total = values.detach().clone()
    dist.all_reduce(total, op=dist.ReduceOp.SUM)
    return total


def gather_rows(local: npt.NDArray[np.float32], positions: npt.NDArray[np.int64], n_rows: int,
                ranks: Ranks) -> npt.NDArray[np.float32]:
    """Every rank's predictions for its ``positions``, put together as the (n_rows, T) whole."""
    full = np.zeros((n_rows, local.shape[1]), dtype=np.float32)
    seen = np.zeros(n_rows, dtype=np.float32)
    full[positions] = local
    seen[positions] = 1.0
    both = torch.from_numpy(np.concatenate([full, seen[:, None]], axis=1))
    both = sum_across(both, ranks)
    out = both.numpy()
    if not np.array_equal(out[:, -1], np.ones(n_rows, dtype=np.float32)):
        bad = int((out[:, -1] != 1).sum())
        raise TrainingError(f"{bad} of {n_rows} eval rows were scored by no rank or by "
                            "several; the ranks disagree on the eval split")
    return np.ascontiguousarray(out[:, :-1])


def subset_rows(rows: SplitRows, positions: npt.NDArray[np.int64]) -> SplitRows:
    """The split rows at ``positions`` only (same shards): one rank's share of a split."""
    return dataclasses.replace(
        rows, shard_id=rows.shard_id[positions], row=rows.row[positions],
        flip=rows.flip[positions], weight=rows.weight[positions], day=rows.day[positions],
        label=rows.label[positions],
    )


def eval_share(
    dataset: Path, rows: SplitRows, fields: tuple[str, ...], *, batch_size: int, ranks: Ranks
) -> tuple[ChunkStream, npt.NDArray[np.int64] | None]:
    """The eval stream of this rank's share of ``rows`` (whole chunks, every world_size-th),
    and the positions of its rows in ``rows``; (the whole stream, None) for one process."""
    from paad_data.model.data import ChunkStream

    whole = ChunkStream(dataset, rows, fields, batch_size=batch_size, shuffle=False)
    if not ranks.distributed:
        return whole, None
    if len(whole.units) < ranks.world_size:
        raise TrainingError(f"{rows.path}: {len(whole.units)} chunk(s) to score, fewer than "
                            f"the {ranks.world_size} ranks; run fewer processes")
    positions = rank_positions([u.positions for u in whole.units], ranks)
    mine = ChunkStream(dataset, subset_rows(rows, positions), fields, batch_size=batch_size,
                       shuffle=False)
    return mine, positions


def cores_per_rank(env: Mapping[str, str] | None = None) -> int:
    """This machine's cores divided among the ranks torchrun started on it."""
    env = os.environ if env is None else env
    try:
        local = max(1, int(env.get("LOCAL_WORLD_SIZE", "1")))
    except ValueError:
        local = 1
    return max(1, (os.cpu_count() or 1) // local)
