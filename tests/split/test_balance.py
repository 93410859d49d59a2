"""Property tests of the pure split: rows to splits by day, and the PAAD balance."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from paad_data import names
from paad_data.splitting import Balance, balance, choose_days, paad_k
from paad_data.splitting.assign import make_splits

DAYS = [f"2021-06-{d:02d}" for d in range(1, 11)]


@st.composite
def datasets(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random recordings, each on a random day, with random labels: (day, recording, anom)."""
    n_rec = draw(st.integers(2, 8))
    rec_days = draw(st.lists(st.sampled_from(DAYS), min_size=n_rec, max_size=n_rec))
    if len(set(rec_days)) < 2:
        rec_days[0] = next(d for d in DAYS if d != rec_days[1])
    lengths = draw(st.lists(st.integers(1, 60), min_size=n_rec, max_size=n_rec))
    rate = draw(st.floats(0.0, 0.6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    day = np.repeat(np.asarray(rec_days), lengths)
    rec = np.repeat(np.asarray([f"r{i}" for i in range(n_rec)]), lengths)
    anomalous = rng.random(len(day)) < rate
    return day, rec, anomalous


@settings(max_examples=150, deadline=None)
@given(datasets(), st.integers(0, 1000), st.data())
def test_splits_are_day_disjoint_and_test_untouched(
    ds: tuple[np.ndarray, np.ndarray, np.ndarray], seed: int, data: st.DataObject
) -> None:
    day, rec, anomalous = ds
    present = sorted(set(day.tolist()))
    count = data.draw(st.integers(1, len(present) - 1))
    plan = choose_days(present, test_count=count)
    out = make_splits(day, rec, anomalous, plan, mode=Balance.PAAD, seed=seed)

    used_days = {split: set(day[sel.rows].tolist()) for split, sel in out.items()}
    assert not used_days[names.SPLIT_TRAIN] & used_days[names.SPLIT_TEST]
    assert used_days[names.SPLIT_TEST] <= set(plan.test)

    test = out[names.SPLIT_TEST]
    expected = np.flatnonzero(np.isin(day, plan.test))
    assert np.array_equal(test.rows, expected)  # every row of the test days, once, in order
    assert not test.flip.any()
    assert (test.weight == 1.0).all()

    train = out[names.SPLIT_TRAIN]
    assert set(day[train.rows].tolist()) <= set(plan.train)
    check_ratio_rule(np.flatnonzero(np.isin(day, plan.train)), rec, anomalous, train)


def check_ratio_rule(members: np.ndarray, rec: np.ndarray, anomalous: np.ndarray, sel) -> None:
    """The reference's rule: every anomaly once as is and once mirrored; the normals 0, k,
    2k, ... of the split in row order, k = round(normals / (2 x anomalous)) - 1, at least 1."""
    n_anom = int(anomalous[members].sum())
    n_norm = len(members) - n_anom
    k = max(1, round(n_norm / (2 * n_anom)) - 1) if n_anom else 1
    assert sel.k == k == paad_k(n_norm, n_anom)
    flipped = sel.rows[sel.flip]
    plain = sel.rows[~sel.flip]
    assert anomalous[flipped].all()
    assert len(np.unique(plain)) == len(plain)
    anom_members = members[anomalous[members]]
    assert np.array_equal(np.sort(flipped), anom_members if n_anom else flipped)
    assert set(anom_members.tolist()) <= set(plain.tolist())
    normals = members[~anomalous[members]]
    expected = normals[::k] if n_anom else normals
    assert np.array_equal(np.sort(plain[~anomalous[plain]]), expected)


@given(
    st.lists(st.booleans(), min_size=1, max_size=300), st.integers(0, 50), st.integers(0, 50)
)
def test_paad_balance_is_deterministic_and_ignores_the_seed(
    labels: list[bool], seed_a: int, seed_b: int
) -> None:
    anomalous = np.asarray(labels)
    rec = np.asarray(["a", "b", "c"])[np.arange(len(labels)) % 3]
    one = balance(rec, anomalous, Balance.PAAD, seed_a)
    two = balance(rec, anomalous, Balance.PAAD, seed_a)
    assert np.array_equal(one.rows, two.rows)
    assert np.array_equal(one.flip, two.flip)
    other = balance(rec, anomalous, Balance.PAAD, seed_b)  # the reference has no seed here
    assert np.array_equal(one.rows, other.rows) and np.array_equal(one.flip, other.flip)


@given(st.lists(st.booleans(), min_size=2, max_size=300))
def test_weights_give_both_classes_equal_total_weight(labels: list[bool]) -> None:
    anomalous = np.asarray(labels)
    sel = balance(np.asarray(["r"] * len(labels)), anomalous, Balance.WEIGHTS)
    assert np.array_equal(sel.rows, np.arange(len(labels)))
    assert not sel.flip.any()
    if anomalous.any() and not anomalous.all():
        w = sel.weight.astype(np.float64)
        np.testing.assert_allclose(w[anomalous].sum(), w[~anomalous].sum(), rtol=1e-5)
        np.testing.assert_allclose(w.sum(), len(labels), rtol=1e-5)
    else:
        assert (sel.weight == 1.0).all()


def test_none_keeps_every_row_once() -> None:
    anomalous = np.asarray([True, False, False, False])
    sel = balance(np.asarray(["r"] * 4), anomalous, Balance.NONE)
    assert sel.rows.tolist() == [0, 1, 2, 3]
    assert not sel.flip.any()


def test_paad_worked_example() -> None:
    # 2 anomalies, 40 normals: k = round(40 / 4) - 1 = 9, so normals 0, 9, 18, 27, 36 of the
    # 40 (rows 0, 9, 19, 28, 38), 2 anomalies and their 2 mirrors.
    anomalous = np.zeros(42, bool)
    anomalous[[10, 30]] = True
    sel = balance(np.asarray(["r"] * 42), anomalous, Balance.PAAD, seed=3)
    assert sel.k == 9
    assert len(sel.rows) == 9
    assert sel.rows[sel.flip].tolist() == [10, 30]
    assert sel.rows[~sel.flip].tolist() == [0, 9, 10, 19, 28, 30, 38]


def test_paper_counts_give_the_reference_9923_rows() -> None:
    # The paper's training set: 29,292 datapoints, 2,258 anomalous, over five days; synthetic
    # index rows with the anomalies spread through five recordings.
    n, n_anom = 29_292, 2_258
    anomalous = np.zeros(n, bool)
    anomalous[np.random.default_rng(0).choice(n, n_anom, replace=False)] = True
    rec = np.repeat([f"day{d}" for d in range(5)], -(-n // 5))[:n]
    sel = balance(rec, anomalous, Balance.PAAD)
    assert sel.k == 5  # round(27,034 / 4,516) - 1
    normals = int((~anomalous[sel.rows]).sum())
    assert normals == 5_407  # ceil(27,034 / 5)
    assert int(sel.flip.sum()) == n_anom and int(anomalous[sel.rows].sum()) == 2 * n_anom
    assert len(sel.rows) == 9_923


def test_k_zero_keeps_every_normal_and_says_so(caplog) -> None:
    # 5 normals, 2 anomalies: round(5 / 4) - 1 = 0, where the reference divides by zero.
    anomalous = np.asarray([False, True, False, False, True, False, False])
    with caplog.at_level("WARNING"):
        sel = balance(np.asarray(["r"] * 7), anomalous, Balance.PAAD)
    assert sel.k == 1
    assert sel.rows[~sel.flip].tolist() == list(range(7))
    assert sel.rows[sel.flip].tolist() == [1, 4]
    assert "k = round(5 / 4) - 1 = 0" in caplog.text and "every normal is kept" in caplog.text
