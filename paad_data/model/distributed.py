"""Training under ``torchrun``: one process per rank, DistributedDataParallel, each rank on
its share of the chunks, the eval predictions gathered so PR-AUC covers the whole split.

torchrun sets RANK, WORLD_SIZE and LOCAL_RANK (with MASTER_ADDR and MASTER_PORT); without
them every function here is the identity of a single process and training runs unchanged.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt
import torch

from paad_data.errors import TrainingError
from paad_data.model.ranks import (
    ENV_LOCAL_RANK,
    ENV_RANK,
    ENV_WORLD_SIZE,
    Ranks,
    rank_positions,
    rank_seed,
    ranks_from_env,
    unit_slice,
)
from paad_data.model.stream import ChunkStream
from paad_data.store.splits import SplitRows

__all__ = ["ENV_LOCAL_RANK", "ENV_RANK", "ENV_WORLD_SIZE", "Ranks", "cores_per_rank",
           "eval_share", "gather_rows", "rank_positions", "rank_seed", "ranks_from_env",
           "start", "stop", "sum_across", "uneven", "unit_slice", "wrap"]

log = logging.getLogger(__name__)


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


def eval_share(
    dataset: Path, rows: SplitRows, fields: tuple[str, ...], *, batch_size: int, ranks: Ranks
) -> tuple[ChunkStream, npt.NDArray[np.int64] | None]:
    """The eval stream of this rank's share of ``rows`` (whole chunks, every world_size-th),
    and the positions of its rows in ``rows``; (the whole stream, None) for one process."""
    whole = ChunkStream(dataset, rows, fields, batch_size=batch_size, shuffle=False)
    if not ranks.distributed:
        return whole, None
    if len(whole.units) < ranks.world_size:
        raise TrainingError(f"{rows.path}: {len(whole.units)} chunk(s) to score, fewer than "
                            f"the {ranks.world_size} ranks; run fewer processes")
    positions = rank_positions([u.positions for u in whole.units], ranks)
    mine = ChunkStream(dataset, rows.subset(positions), fields, batch_size=batch_size,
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
