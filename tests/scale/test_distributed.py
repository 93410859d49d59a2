"""The pure parts of training under torchrun: ranks from the environment, the partition of
chunk units among ranks and loader workers, and putting the eval predictions together."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from paad_data.errors import TrainingError
from paad_data.model.distributed import (
    Ranks,
    cores_per_rank,
    gather_rows,
    rank_positions,
    rank_seed,
    ranks_from_env,
    unit_slice,
)


def test_ranks_from_torchrun_environment() -> None:
    assert ranks_from_env({}) == Ranks()
    assert not Ranks().distributed and Ranks().is_main
    ranks = ranks_from_env({"RANK": "1", "WORLD_SIZE": "2", "LOCAL_RANK": "1"})
    assert ranks == Ranks(1, 2, 1)
    assert ranks.distributed and not ranks.is_main


@pytest.mark.parametrize("env", [
    {"RANK": "x", "WORLD_SIZE": "2"},
    {"RANK": "2", "WORLD_SIZE": "2"},
    {"RANK": "0", "WORLD_SIZE": "0"},
    {"WORLD_SIZE": "2"},
])
def test_bad_torchrun_environment_is_a_training_error(env) -> None:
    with pytest.raises(TrainingError, match="RANK"):
        ranks_from_env(env)


@given(seed=st.integers(-(2**31), 2**31), world=st.integers(1, 64))
def test_rank_seeds_differ_and_rank_0_keeps_the_seed(seed: int, world: int) -> None:
    seeds = [rank_seed(seed, Ranks(rank, world)) for rank in range(world)]
    assert seeds[0] == seed == rank_seed(seed, Ranks())
    assert len({s % 2**32 for s in seeds}) == world  # torch's CPU generator keeps 32 bits


def test_ranks_draw_different_dropout_masks() -> None:
    import torch

    masks = []
    for rank in range(2):
        torch.manual_seed(rank_seed(100_003 + 1, Ranks(rank, 2)))
        masks.append(torch.nn.functional.dropout(torch.ones(256), 0.5) > 0)
    assert not torch.equal(masks[0], masks[1])


@given(n_units=st.integers(0, 200), world=st.integers(1, 8), workers=st.integers(1, 6))
def test_every_unit_goes_to_exactly_one_rank_and_worker(n_units, world, workers) -> None:
    units = list(range(n_units))
    taken = [u for rank in range(world) for w in range(workers)
             for u in units[unit_slice(Ranks(rank, world), w, workers)]]
    assert sorted(taken) == units
    # One process keeps the single-process split among its loader workers.
    for w in range(workers):
        assert units[unit_slice(Ranks(), w, workers)] == units[w::workers]


@given(sizes=st.lists(st.integers(1, 40), max_size=30), world=st.integers(1, 5))
def test_rank_positions_partition_the_rows(sizes, world) -> None:
    bounds = np.cumsum([0, *sizes])
    units = [np.arange(a, b, dtype=np.int64) for a, b in itertools.pairwise(bounds)]
    parts = [rank_positions(units, Ranks(r, world)) for r in range(world)]
    assert sorted(np.concatenate([np.zeros(0, np.int64), *parts]).tolist()) == list(
        range(int(bounds[-1])))


def test_gather_rows_in_one_process_places_rows_and_checks_coverage() -> None:
    local = np.arange(6, dtype=np.float32).reshape(3, 2)
    out = gather_rows(local, np.array([2, 0, 1]), 3, Ranks())
    assert out.tolist() == [[2, 3], [4, 5], [0, 1]]
    with pytest.raises(TrainingError, match="1 of 4 eval rows"):
        gather_rows(local, np.array([2, 0, 1]), 4, Ranks())


def test_cores_are_divided_among_local_ranks() -> None:
    assert cores_per_rank({}) >= 1
    assert cores_per_rank({"LOCAL_WORLD_SIZE": "1000"}) == 1
    assert cores_per_rank({"LOCAL_WORLD_SIZE": "1"}) >= cores_per_rank({"LOCAL_WORLD_SIZE": "2"})
