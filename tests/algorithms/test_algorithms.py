"""Ask/tell algorithms on a toy, deterministic, simulator-free outcome function."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import numpy as np
import pytest

from e2r.algorithms import ALGORITHMS, E2R, NS, NSMBS, OPERATORS, RandomSearch
from e2r.algorithms.base import OP_EXPLORE, OP_GAUSSIAN, OP_REFINE
from e2r.core.novelty import multi_novelty
from e2r.core.selection import most_novel
from e2r.outcome import apply_eligibility, canonical_quaternion, empty_outcomes

DIM = 10  # 3 way-points of 3 genes + closure gene
T = 4
SMALL = dict(mu=12, lambda_=8, seed=0)
CLASSES = [RandomSearch, NS, NSMBS, E2R]


def toy_outcomes(genomes: np.ndarray, succeed: bool = True):
    """Deterministic fake rollouts: invalid if g0 > 0.9, touched if |g1| < 0.5, success if also g2 > 0.2."""
    g = np.asarray(genomes)
    n = len(g)
    out = empty_outcomes(n, T)
    out.valid[:] = g[:, 0] <= 0.9
    out.touched[:] = out.valid & (np.abs(g[:, 1]) < 0.5)
    out.success[:] = out.touched & (g[:, 2] > 0.2) & succeed
    out.t_touch[out.touched] = 2
    out.b1[:] = g[:, 0:3]
    out.b2[:] = g[:, 3:6]
    out.b3[:] = canonical_quaternion(np.c_[g[:, 6:9], np.full(n, 2.0)])
    out.b4[:] = 0.5 * g[:, 0:3] + g[:, 9:10]
    out.b5[:] = canonical_quaternion(np.c_[g[:, 3:6], np.full(n, 1.5)])
    out.ee_path[:] = g[:, None, :3]
    return apply_eligibility(out)


def run(algo, n_steps: int, succeed_after: int = 0, log: list | None = None):
    """``n_steps`` ask/tell rounds; successes allowed once ``n_evaluated >= succeed_after``."""
    for _ in range(n_steps):
        x = algo.ask()
        if log is not None:
            log.append(x)
        algo.tell(x, toy_outcomes(x, succeed=algo.n_evaluated >= succeed_after))
    return algo


def json_npz_roundtrip(state: dict) -> dict:
    """Serialise as a JSON document plus an ``.npz`` of its arrays (allow_pickle=False), and back."""
    arrays: dict[str, np.ndarray] = {}

    def enc(x):
        if isinstance(x, np.ndarray):
            key = f"a{len(arrays)}"
            arrays[key] = x
            return {"__array__": key}
        if isinstance(x, dict):
            assert all(isinstance(k, str) for k in x)
            return {k: enc(v) for k, v in x.items()}
        if isinstance(x, list):
            return [enc(v) for v in x]
        assert type(x) in (int, float, str, bool), type(x)
        return x

    text = json.dumps(enc(state))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    npz = np.load(buf, allow_pickle=False)

    def dec(x):
        if isinstance(x, dict):
            return npz[x["__array__"]] if set(x) == {"__array__"} else {k: dec(v) for k, v in x.items()}
        if isinstance(x, list):
            return [dec(v) for v in x]
        return x

    return dec(json.loads(text))


# ---------------------------------------------------------------------------------- protocol
@pytest.mark.parametrize("cls", CLASSES)
def test_ask_sizes_bounds_and_counters(cls):
    algo = cls(DIM, **SMALL)
    assert algo.next_batch_size == 12
    x = algo.ask()
    assert x.shape == (12, DIM) and x.dtype == np.float64 and np.abs(x).max() <= 1
    assert algo.next_batch_size == 12  # pending batch
    info = algo.tell(x, toy_outcomes(x))
    assert algo.generation == 0 and algo.n_evaluated == 12
    assert np.all(info["operator"] == OPERATORS.index("init"))
    for gen in range(1, 4):
        assert algo.next_batch_size == 8
        x = algo.ask()
        assert x.shape == (8, DIM) and np.abs(x).max() <= 1
        info = algo.tell(x, toy_outcomes(x))
        assert algo.generation == gen and algo.n_evaluated == 12 + 8 * gen
        assert info["rollout_index"].tolist() == list(range(12 + 8 * (gen - 1), 12 + 8 * gen))
        for key in ("success", "survived", "archived"):
            assert info[key].shape == (8,) and info[key].dtype == bool
        assert len(algo.population) == 12
    assert sorted(ALGORITHMS) == ["e2r", "ns", "nsmbs", "random"] and ALGORITHMS[cls.name] is cls


@pytest.mark.parametrize("cls", CLASSES)
def test_alternation_guard(cls):
    algo = cls(DIM, **SMALL)
    with pytest.raises(RuntimeError, match="call ask"):
        algo.tell(np.zeros((12, DIM)), toy_outcomes(np.zeros((12, DIM))))
    x = algo.ask()
    with pytest.raises(RuntimeError, match="twice"):
        algo.ask()
    algo.tell(x, toy_outcomes(x))
    with pytest.raises(RuntimeError):
        algo.tell(x, toy_outcomes(x))


@pytest.mark.parametrize("cls", CLASSES)
def test_shape_checks(cls):
    algo = cls(DIM, **SMALL)
    x = algo.ask()
    with pytest.raises(ValueError, match=r"\(12, 10\)"):
        algo.tell(x[:5], toy_outcomes(x[:5]))
    with pytest.raises(ValueError, match=r"\(12, 10\)"):
        algo.tell(x[:, :9], toy_outcomes(x))
    with pytest.raises(ValueError, match=r"outcomes\.valid"):
        algo.tell(x, toy_outcomes(x[:11]))
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        algo.tell(x * 3, toy_outcomes(x))
    with pytest.raises(TypeError):
        algo.tell(x, {"valid": np.ones(12, bool)})
    algo.tell(x, toy_outcomes(x))  # still pending after the failed attempts


def test_constructor_validation():
    with pytest.raises(TypeError):
        E2R(DIM, seed=1.5)
    with pytest.raises(ValueError):
        E2R(DIM, seed=0, p_e=0.7, p_r=0.5)
    with pytest.raises(ValueError):
        NS(DIM, seed=0, archive_mode="best")
    with pytest.raises(ValueError):
        NSMBS(DIM, seed=0, knn_backend="faiss")


@pytest.mark.parametrize("cls", CLASSES)
def test_seed_reproducibility(cls):
    logs = [[], [], []]
    run(cls(DIM, mu=12, lambda_=8, seed=5), 6, log=logs[0])
    run(cls(DIM, mu=12, lambda_=8, seed=np.random.SeedSequence(5)), 6, log=logs[1])
    run(cls(DIM, mu=12, lambda_=8, seed=6), 6, log=logs[2])
    assert all(np.array_equal(a, b) for a, b in zip(logs[0], logs[1]))
    assert all(not np.array_equal(a, b) for a, b in zip(logs[0], logs[2]))  # every batch, not just the first


@pytest.mark.parametrize("cls", CLASSES)
def test_seed_drives_every_stream_not_only_the_initial_population(cls):
    """Generation 0 given (the same stored genomes for both seeds): the later batches of seeds 5
    and 6 still differ, generation after generation, so the seed reaches the parent, mutation and
    selection streams, not only the initial draw that the descendants would inherit."""
    start = np.random.default_rng(0).uniform(-1, 1, (12, DIM))
    logs = [[], []]
    for seed, log in zip((5, 6), logs):
        algo = cls(DIM, mu=12, lambda_=8, seed=seed)
        algo.set_initial_genomes(start)
        run(algo, 6, log=log)
    assert np.array_equal(logs[0][0], start) and np.array_equal(logs[1][0], start)
    assert all(not np.array_equal(a, b) for a, b in zip(logs[0][1:], logs[1][1:]))


# ---------------------------------------------------------------------------------- checkpointing
def assert_same_future(a, b, n_steps: int, succeed_after: int = 0):
    la, lb = [], []
    run(a, n_steps, succeed_after, la)
    run(b, n_steps, succeed_after, lb)
    for x, y in zip(la, lb):
        assert x.shape == y.shape and np.array_equal(x, y)
    assert a.n_evaluated == b.n_evaluated and a.generation == b.generation
    assert np.array_equal(a.successes.genomes, b.successes.genomes)
    assert np.array_equal(a.population, b.population)


@pytest.mark.parametrize("cls", CLASSES)
def test_state_dict_round_trip(cls):
    algo = run(cls(DIM, **SMALL), 6)
    fresh = cls(DIM, **{**SMALL, "seed": 99})  # the seed is irrelevant once the state is loaded
    fresh.load_state_dict(json_npz_roundtrip(algo.state_dict()))
    assert_same_future(algo, fresh, 8)


@pytest.mark.parametrize("cls", CLASSES)
def test_state_dict_round_trip_between_ask_and_tell(cls):
    algo = run(cls(DIM, **SMALL), 3)
    x = algo.ask()
    fresh = cls(DIM, **SMALL)
    fresh.load_state_dict(json_npz_roundtrip(algo.state_dict()))
    assert np.array_equal(fresh.pending_genomes, x)
    with pytest.raises(RuntimeError):
        fresh.ask()
    algo.tell(x, toy_outcomes(x))
    fresh.tell(x, toy_outcomes(x))
    assert_same_future(algo, fresh, 4)


def test_e2r_state_round_trip_after_restart_and_regeneration():
    kw = dict(mu=12, lambda_=8, seed=3, g_i=3, g_r=2)
    algo = E2R(DIM, **kw)
    # no success before 60 evaluations: restart at generation 3, then successes and regenerations
    run(algo, 14, succeed_after=60)
    assert algo.n_restarts >= 1 and algo.n_regenerations >= 1 and len(algo.successes) > 0
    fresh = E2R(DIM, **kw)
    fresh.load_state_dict(json_npz_roundtrip(algo.state_dict()))
    assert fresh.n_restarts == algo.n_restarts and np.array_equal(fresh.last_regeneration, algo.last_regeneration)
    assert_same_future(algo, fresh, 10, succeed_after=60)
    with pytest.raises(ValueError, match="config"):
        E2R(DIM, **{**kw, "g_r": 5}).load_state_dict(algo.state_dict())
    with pytest.raises(ValueError):
        NSMBS(DIM, mu=12, lambda_=8, seed=0).load_state_dict(algo.state_dict())


# ---------------------------------------------------------------------------------- archives
@pytest.mark.parametrize("cls", CLASSES)
def test_success_archive_holds_every_success(cls):
    algo = cls(DIM, **SMALL)
    genomes, rollout, gens = [], [], []
    for _ in range(8):
        x = algo.ask()
        out = toy_outcomes(x)
        gen = algo.generation + (algo.population_outcomes is not None)
        info = algo.tell(x, out)
        assert np.array_equal(info["success"], out.success)
        genomes.append(x[out.success])
        rollout.append(info["rollout_index"][out.success])
        gens += [gen] * int(out.success.sum())
    a_s = algo.successes
    assert np.array_equal(a_s.genomes, np.concatenate(genomes))
    assert np.array_equal(a_s.rollout_index, np.concatenate(rollout))
    assert a_s.generation.tolist() == gens
    assert a_s.outcomes.success.all() and len(a_s.outcomes) == len(a_s)
    np.testing.assert_array_equal(a_s.outcomes.b2, toy_outcomes(a_s.genomes).b2)


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_novelty_archive_gets_n_a_random_valid_offspring(cls):
    algo = run(cls(DIM, mu=12, lambda_=8, n_a=3, seed=1), 1)
    assert all(len(v) == 0 for v in algo.archive.values())  # generation 0 archives nothing
    x = algo.ask()
    out = toy_outcomes(x)
    out.valid[[0, 2, 5]] = False  # invalid offspring: never archived
    out = apply_eligibility(out)
    info = algo.tell(x, out)
    rows = np.nonzero(info["archived"])[0]
    assert len(rows) == 3 and not set(rows.tolist()) & {0, 2, 5}
    arch = algo.archive
    assert set(arch) == set(algo.descriptor_names)
    desc = algo.descriptors(out)
    for name in arch:  # the archive holds exactly those offspring's descriptors, in row order
        np.testing.assert_array_equal(arch[name], desc[name][rows])
    # another generation appends its own 3 rows after them
    x2 = algo.ask()
    info2 = algo.tell(x2, toy_outcomes(x2))
    rows2 = np.nonzero(info2["archived"])[0]
    desc2 = algo.descriptors(toy_outcomes(x2))
    for name in algo.archive:
        np.testing.assert_array_equal(algo.archive[name], np.concatenate([desc[name][rows], desc2[name][rows2]]))
    # draws differ between generations and seeds: the choice is random, not the first rows
    picks = set()
    for seed in range(6):
        a = run(cls(DIM, mu=12, lambda_=8, n_a=3, seed=seed), 1)
        xa = a.ask()
        picks.add(tuple(np.nonzero(a.tell(xa, toy_outcomes(xa * 0.1))["archived"])[0].tolist()))
    assert len(picks) > 1


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_invalid_rollouts_never_selected(cls):
    algo = cls(DIM, **SMALL)
    for _ in range(5):
        x = algo.ask()
        algo.tell(x, toy_outcomes(x))
        assert algo.population_outcomes.valid.all() or algo.generation == 0
    # an all-invalid batch does not break anything
    x = algo.ask()
    out = toy_outcomes(x)
    out.valid[:] = False
    info = algo.tell(x, apply_eligibility(out))
    assert not info["survived"].any() and not info["archived"].any()
    assert all(np.isnan(v).all() for v in info["novelty"].values())
    assert len(algo.population) == 12


def test_random_survivors_are_a_sample_of_the_pool():
    algo = run(RandomSearch(DIM, **SMALL), 1)
    pop = algo.population.copy()
    x = algo.ask()
    algo.tell(x, toy_outcomes(x))
    pool = np.concatenate([pop, x])
    rows = [np.nonzero((pool == p).all(axis=1))[0] for p in algo.population]
    assert all(len(r) for r in rows)
    assert len({int(r[0]) for r in rows}) == 12  # no copies


def test_ns_descriptor_concatenates_with_zeros():
    x = np.array([[0.0, 0.0, 0.5] + [0.1] * 7, [0.0, 0.9, 0.5] + [0.1] * 7, [0.95] + [0.0] * 9])
    out = toy_outcomes(x)  # success, valid-not-touched, invalid
    bd = NS(DIM, seed=0).descriptors(out)["ns"]
    assert bd.shape == (3, 17)  # 3 + 3 + 4 + 3 + 4
    np.testing.assert_array_equal(bd[0], np.concatenate([out.b1[0], out.b2[0], out.b3[0], out.b4[0], out.b5[0]]))
    # untouched: b1 and b4 (authors' qd_grasp code), the rest 0
    np.testing.assert_array_equal(bd[1], np.concatenate([out.b1[1], np.zeros(7), out.b4[1], np.zeros(4)]))
    assert np.isnan(bd[2]).all()
    bd_morel = NS(DIM, seed=0, eligibility="morel").descriptors(out)["ns"]  # Morel's: b1 only
    np.testing.assert_array_equal(bd_morel[0], bd[0])
    np.testing.assert_array_equal(bd_morel[1], np.concatenate([out.b1[1], np.zeros(14)]))


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_eligibility_convention_is_a_recorded_hyper_parameter(cls):
    x = np.array([[0.0, 0.0, 0.5] + [0.1] * 7, [0.0, 0.2, -0.5] + [0.3] * 7, [0.0, 0.9, 0.5] + [0.1] * 7])
    out = toy_outcomes(x)  # success, touching failure, valid-not-touched
    assert cls(DIM, seed=0).config["eligibility"] == "qd_grasp"
    assert cls(DIM, seed=0, eligibility="morel").config["eligibility"] == "morel"
    if cls is not NS:
        new = cls(DIM, seed=0).descriptors(out)
        old = cls(DIM, seed=0, eligibility="morel").descriptors(out)
        assert not np.isnan(new["b2"][1]).any() and np.isnan(old["b2"][1]).all()  # b2: touched vs success
        assert np.isnan(new["b3"][1]).all() and np.isnan(old["b3"][1]).all()
        if "b4" in new:
            assert not np.isnan(new["b4"][2]).any() and np.isnan(old["b4"][2]).all()  # b4: valid vs touched
    assert "b4" not in NSMBS.descriptor_names  # the authors' 'nsmbs' set has no b4
    with pytest.raises(ValueError, match="unknown eligibility convention"):
        cls(DIM, seed=0, eligibility="all")
    state = cls(DIM, seed=0, eligibility="morel").state_dict()
    with pytest.raises(ValueError, match="another config"):
        cls(DIM, seed=0).load_state_dict(state)


@pytest.mark.parametrize("archive_mode", ["random", "novelty"])
def test_ns_survivors_are_most_novel(archive_mode):
    algo = run(NS(DIM, **SMALL, n_a=3, archive_mode=archive_mode), 4)
    pop, pop_out, arch = algo.population.copy(), algo.population_outcomes, algo.archive["ns"].copy()
    x = algo.ask()
    out = toy_outcomes(x)
    info = algo.tell(x, out)
    pool = np.concatenate([pop, x])
    bd = algo.descriptors(type(out).concatenate([pop_out, out]))["ns"]
    nov = multi_novelty({"ns": bd}, {"ns": np.concatenate([bd, arch])}, 15, True)["ns"]
    np.testing.assert_allclose(info["novelty"]["ns"], nov[12:])
    np.testing.assert_array_equal(algo.population, pool[most_novel(nov, 12)])
    if archive_mode == "novelty":
        np.testing.assert_array_equal(np.nonzero(info["archived"])[0], np.sort(most_novel(nov[12:], 3)))


def line_outcomes(b1_x, b4_x, valid) :
    """Valid untouched rollouts (only b1 and b4 eligible) whose b1 and b4 lie on the x axis at
    the given abscissae; ``valid`` False rows are invalid (nothing eligible)."""
    n = len(b1_x)
    out = empty_outcomes(n, T)
    out.valid[:] = valid
    out.b1[:] = out.b4[:] = 0.0
    out.b1[:, 0], out.b4[:, 0] = b1_x, b4_x
    out.b2[:] = out.b3[:] = out.b5[:] = 0.0
    return apply_eligibility(out)


@pytest.mark.parametrize("cls", [NSMBS, E2R])
def test_multi_descriptor_survivors_by_hand(cls):
    """mu = lambda = 3, k = 1, no archive; pool = 3 parents + 3 offspring (row 5 invalid).
    b1 x = [0, 0.1, 2, 4.5, 5]: novelty (distance to the nearest other) [0.1, 0.1, 1.9, 0.5, 0.5],
    ranking 2, 3, 4, 0, 1 (ties to the lower row). b4 x = [0, 3, 3.2, 10, 6]: novelty
    [3, 0.2, 0.2, 4, 2.8], ranking 3, 0, 4, 1, 2. NSMBS uses b1, b2, b3, b5: only b1 is eligible,
    so every pick is on b1: rows 2, 3, 4. E2R's live descriptors are b1 and b4; seed 3's selection
    stream draws b4, b4, b1 (asserted below): row 3, then row 0 (b4's next), then row 2 (b1's
    head), so not b1's top three [2, 3, 4] nor b4's [3, 0, 4]."""
    algo = cls(DIM, mu=3, lambda_=3, k=1, n_a=0, seed=3)
    x0 = algo.ask()
    algo.tell(x0, line_outcomes([0.0, 0.1, 2.0], [0.0, 3.0, 3.2], [True] * 3))
    x = algo.ask()
    sel = np.random.Generator(np.random.PCG64())
    sel.bit_generator.state = algo.state_dict()["rng"]["selection"]
    info = algo.tell(x, line_outcomes([4.5, 5.0, 9.0], [10.0, 6.0, 9.0], [True, True, False]))
    pool = np.concatenate([x0, x])
    np.testing.assert_allclose(info["novelty"]["b1"], [0.5, 0.5, np.nan], rtol=1e-12)
    for name in set(cls.descriptor_names) - {"b1", "b4"}:
        assert np.isnan(info["novelty"][name]).all()
    if cls is NSMBS:
        expected = [2, 3, 4]
    else:
        np.testing.assert_allclose(info["novelty"]["b4"], [4.0, 2.8, np.nan], rtol=1e-12)
        assert [int(sel.integers(2)) for _ in range(3)] == [1, 1, 0]  # b4, b4, b1 (live: b1, b4)
        expected = [3, 0, 2]
    np.testing.assert_array_equal(algo.population, pool[expected])
    assert info["survived"].tolist() == [r in expected for r in (3, 4, 5)]
    assert not info["archived"].any()


# ---------------------------------------------------------------------------------- E2R specifics
def test_e2r_impatience_restart_batches():
    algo = E2R(DIM, mu=12, lambda_=8, seed=0, g_i=3, g_r=2)
    sizes, gens = [], []
    for _ in range(10):
        predicted = algo.next_batch_size
        x = algo.ask()
        assert len(x) == predicted
        if len(x) == 12 and algo.generation > 0:
            assert len(algo.archive.get("b1", [])) == 0  # the novelty archive was reset
        algo.tell(x, toy_outcomes(x, succeed=False))
        sizes.append(len(x))
        gens.append(algo.generation)
    # init, g1, g2, restart(g3), g3, g4, g5, restart(g6), g6, g7
    assert sizes == [12, 8, 8, 12, 8, 8, 8, 12, 8, 8]
    assert gens == [0, 1, 2, 2, 3, 4, 5, 5, 6, 7]
    assert algo.n_restarts == 2 and algo.n_regenerations == 0 and algo.n_evaluated == 12 * 3 + 8 * 7


def test_e2r_no_restart_once_a_success_exists():
    """The same run twice (g_i = 2, 8 ask/tell rounds): without any success, generations 2 and 4
    start with a restart (init, g1, restart, g2, g3, restart, g4, g5); with a success from
    generation 0 on, none does."""
    sizes = {}
    for succeed_after in (10**9, 0):
        algo = E2R(DIM, mu=12, lambda_=8, seed=0, g_i=2, g_r=1000)
        log: list = []
        run(algo, 8, succeed_after=succeed_after, log=log)
        sizes[succeed_after] = ([len(x) for x in log], algo.n_restarts, len(algo.successes))
    assert sizes[10**9] == ([12, 8, 12, 8, 8, 12, 8, 8], 2, 0)
    batches, restarts, n_s = sizes[0]
    assert batches == [12] + [8] * 7 and restarts == 0 and n_s > 0


def success_line_outcomes(b4_x, b2_x, success=None):
    """Rollouts whose b4 and b2 lie on the x axis at the given abscissae, b1, b3 and b5 equal for
    all (so their novelty is 0: the nearest other is a duplicate); successes unless ``success``."""
    n = len(b4_x)
    out = empty_outcomes(n, T)
    ok = np.ones(n, bool) if success is None else np.asarray(success)
    out.valid[:] = True
    out.touched[:] = out.success[:] = ok
    out.t_touch[ok] = 2
    out.b1[:] = out.b2[:] = out.b4[:] = 0.0
    out.b4[:, 0], out.b2[:, 0] = b4_x, b2_x
    out.b3[:] = out.b5[:] = [0.0, 0.0, 0.0, 1.0]
    out.ee_path[:] = 0.0
    return apply_eligibility(out)


def test_e2r_regeneration_picks_most_novel_successes():
    """By hand, k = 1 (novelty = distance to the nearest other success), mu = 4, g_r = 1.
    Generation 0: successes 0..2, b4 x = [0, 1, 5] (novelty [1, 1, 4]), b2 x = [0, 3, 3.2]
    ([3, 0.2, 0.2]); n_R = max(1, 3 // 2) = 1: approach row 2, prehension row 0.
    Generation 1 adds successes 3..5, b4 x = [5.1, 10, 2.5], b2 x = [7, 0.5, 9]. Exact b4 novelty
    [1, 1, 0.1, 0.1, 4.9, 1.5]; n_R = 2: approach rows 4, 5. Exact b2 novelty
    [0.5, 0.2, 0.2, 2, 0.5, 2], rows 4, 5 left out: prehension rows 3, 0. The kept values of rows
    0..2 are upper bounds now (the archive had more than k points): row 2's 4 and row 0's 3 rank
    first until recomputed (0.1 and 0.5), row 1 never ranks high enough to be recomputed."""
    algo = E2R(DIM, mu=4, lambda_=3, k=1, n_a=0, g_r=1, seed=0)
    x0 = algo.ask()
    algo.tell(x0, success_line_outcomes([0.0, 1.0, 5.0, 0.0], [0.0, 3.0, 3.2, 0.0], [True, True, True, False]))
    x1 = algo.ask()  # generation 1: regenerate, then offspring
    assert algo.n_regenerations == 1 and algo.last_regeneration.tolist() == [2, 0]
    np.testing.assert_array_equal(algo.population, x0[[2, 0]])
    info = algo.tell(x1, success_line_outcomes([5.1, 10.0, 2.5], [7.0, 0.5, 9.0]))
    assert set(info["operator"].tolist()) <= {OP_EXPLORE, OP_REFINE}  # after the first success
    x2 = algo.ask()
    assert algo.n_regenerations == 2 and algo.last_regeneration.tolist() == [4, 5, 3, 0]
    np.testing.assert_array_equal(algo.population, np.concatenate([x1[[1, 2, 0]], x0[[0]]]))
    assert algo.population_outcomes.success.all()
    # the upper-bound path was taken: success 1's b4 value is still the generation-0 bound
    assert algo._success_novelty["b4"].fresh.tolist() == [True, False, True, True, True, True]
    assert algo._success_novelty["b4"].bound[1] == 1.0
    algo.tell(x2, success_line_outcomes([0.0] * 3, [0.0] * 3, [False] * 3))
    assert algo.n_evaluated == 4 + 3 + 3  # regenerated individuals are not re-evaluated
    # the reference path (all-against-all at every regeneration) picks the same
    ref = E2R(DIM, mu=4, lambda_=3, k=1, n_a=0, g_r=1, seed=0)
    ref.reference_knn = True
    ref.successes.add(algo.successes.genomes, algo.successes.outcomes, algo.successes.rollout_index, 1)
    assert ref.regeneration_indices().tolist() == [4, 5, 3, 0]


def test_e2r_mutate_er_block_sigmas():
    algo = E2R(DIM, seed=0, sigma_explore=0.2, sigma_refine=0.3)
    parents = np.zeros((4000, DIM))
    children, ops = algo.mutate(parents)
    assert np.all(ops == OP_GAUSSIAN)  # before any success
    np.testing.assert_allclose(children.std(axis=0), 0.1, rtol=0.1)
    run(algo, 1)
    assert len(algo.successes) > 0
    children, ops = algo.mutate(parents)
    explore, refine = ops == OP_EXPLORE, ops == OP_REFINE
    assert explore.sum() + refine.sum() == 4000 and 0.45 < explore.mean() < 0.55
    wp1, rest = slice(0, 3), slice(3, DIM)
    np.testing.assert_allclose(children[explore][:, wp1].std(axis=0), 0.2, rtol=0.1)
    np.testing.assert_allclose(children[explore][:, rest].std(axis=0), 0.01, rtol=0.1)
    np.testing.assert_allclose(children[refine][:, wp1].std(axis=0), 0.02, rtol=0.1)
    np.testing.assert_allclose(children[refine][:, rest].std(axis=0), 0.3, rtol=0.1)


def test_e2r_genome_layout_and_custom_n_arm():
    assert E2R(22, seed=0).n_arm == 7
    algo = E2R(23, seed=0, n_arm=7)  # e.g. an extra primitive gene after the closure gene
    assert algo.explore_sigma[:7].tolist() == [0.14] * 7 and algo.explore_sigma[7:].tolist() == [0.01] * 16
    assert algo.refine_sigma[:7].tolist() == [0.02] * 7 and algo.refine_sigma[7:].tolist() == [0.05] * 16


def test_no_pybullet_import():
    code = "import e2r.algorithms, e2r.core, sys; assert 'pybullet' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_paper_defaults_are_pinned():
    """Huber et al., Sec. IV / Algorithm 1: mu = 100, lambda = 50, p_e = p_r = 0.5, G_I = 500,
    G_R = 10, n_a = 10, k = 15; the baselines share mu, lambda, k and n_a. Also what a run resolves."""
    from e2r.runs.run import RunConfig

    paper = {"mu": 100, "lambda_": 50, "p_e": 0.5, "p_r": 0.5, "g_i": 500, "g_r": 10, "n_a": 10, "k": 15}
    cfg = E2R(22, seed=0).config
    assert {k: cfg[k] for k in paper} == paper
    for cls in (NS, NSMBS):
        c = cls(22, seed=0).config
        assert (c["mu"], c["lambda_"], c["k"], c["n_a"]) == (100, 50, 15, 10)
    c = RandomSearch(22, seed=0).config
    assert (c["mu"], c["lambda_"]) == (100, 50)
    params = RunConfig(algo="e2r").resolved().params
    assert {k: params[k] for k in paper} == paper and params["eligibility"] == "qd_grasp"
    algo = E2R(22, seed=0)
    assert algo.next_batch_size == 100  # generation 0 is mu rollouts, then lambda per generation
    algo.tell(algo.ask(), toy_outcomes(np.zeros((100, 22)) + 0.95))  # all invalid
    assert algo.next_batch_size == 50


def test_random_search_does_not_depend_on_the_eligibility_convention():
    """Random reads no descriptor: outcomes blanked under Morel's convention (the package's before
    issue 10) or under the default give the same genomes and successes, so its benchmark runs
    are unchanged by the eligibility change."""
    from e2r.outcome import eligibility

    def morel_outcomes(x):
        out = toy_outcomes(x)
        for name, mask in eligibility(out.valid, out.touched, out.success, "morel").items():
            getattr(out, name)[~mask] = np.nan
        return out

    a, b = RandomSearch(DIM, **SMALL), RandomSearch(DIM, **SMALL)
    for _ in range(6):
        xa, xb = a.ask(), b.ask()
        np.testing.assert_array_equal(xa, xb)
        a.tell(xa, toy_outcomes(xa))
        b.tell(xb, morel_outcomes(xb))
    np.testing.assert_array_equal(a.successes.genomes, b.successes.genomes)
    assert len(a.successes) > 0
    assert "eligibility" not in a.config  # nor does its configuration (same run digest as before)


# ---------------------------------------------------------------------------------- qd_grasp variants
def b1_line_outcomes(b1_x, valid):
    """Valid untouched rollouts whose b1 lies on the x axis at ``b1_x`` (b4 equal for all)."""
    return line_outcomes(b1_x, [0.0] * len(b1_x), valid)


@pytest.mark.parametrize("cls", [NSMBS, E2R])
def test_archive_mode_novelty_takes_the_most_novel_on_the_first_descriptor(cls):
    """mu = 3, lambda = 4, k = 1, n_a = 2. b1 x: parents [0, 0.1, 2], offspring [4, 5.5, 8, 9]
    with the last invalid. Offspring novelty on b1 (distance to the nearest other valid one):
    4 -> 1.5 (5.5), 5.5 -> 1.5 (4), 8 -> 2.5 (5.5): archived rows 0 and 2 (the 1.5 tie goes to
    the lower row), for every seed. The paper's random draw takes {0, 2} one time in three."""
    for seed in range(5):
        algo = cls(DIM, mu=3, lambda_=4, k=1, n_a=2, seed=seed, archive_mode="novelty")
        algo.tell(algo.ask(), b1_line_outcomes([0.0, 0.1, 2.0], [True] * 3))
        x = algo.ask()
        info = algo.tell(x, b1_line_outcomes([4.0, 5.5, 8.0, 9.0], [True, True, True, False]))
        assert np.nonzero(info["archived"])[0].tolist() == [0, 2]
        np.testing.assert_array_equal(algo.archive["b1"][:, 0], [4.0, 8.0])
    assert algo.config["archive_mode"] == "novelty"


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_archive_cap_keeps_nine_tenths_at_random_once_reached(cls):
    """n_a = 3 per generation, cap 9: sizes 3, 6, then 9 >= 9 -> int(0.9 * 9) = 8, 11 -> 9,
    12 -> 10, 13 -> 11 (qd_grasp: checked after each addition, len >= limit, keep 90 %). The kept
    rows are rows of the archive before the cut, in order. No cap (default): 3, 6, 9, 12, ..."""
    algo = cls(DIM, mu=12, lambda_=8, n_a=3, seed=0, archive_cap=9)
    plain = cls(DIM, mu=12, lambda_=8, n_a=3, seed=0)
    run(algo, 1)
    run(plain, 1)
    sizes, plain_sizes = [], []
    name = algo.descriptor_names[0]
    for _ in range(6):
        x = algo.ask()
        before = algo.archive[name].copy() if algo.archive else algo.descriptors(toy_outcomes(x))[name][:0]
        info = algo.tell(x, toy_outcomes(x))
        sizes.append(len(algo.archive[name]))
        grown = np.concatenate([before, algo.descriptors(toy_outcomes(x))[name][info["archived"]]])
        after = algo.archive[name]
        if len(after) < len(grown):  # a cut: an ordered subset of the grown archive
            idx = [int(np.nonzero((grown == row).all(axis=1))[0][0]) for row in after]
            assert idx == sorted(idx) and len(set(idx)) == len(idx)
        run(plain, 1)
        plain_sizes.append(len(plain.archive[name]))
    assert sizes == [3, 6, 8, 9, 10, 11]
    assert plain_sizes == [3, 6, 9, 12, 15, 18]


def test_tournament_survivors_come_from_qd_grasp_tournaments():
    """NSMBS with tournament = 0.5: the survivors are multi_bc_tournament's picks (tested by hand in
    tests/core) drawn from the selection stream, put-back included: on a pool where one row is far
    more novel than the rest, it survives several times; the paper's multiBCSel keeps it once."""
    from e2r.core.selection import multi_bc_tournament

    algo = NSMBS(DIM, mu=6, lambda_=6, k=1, n_a=0, seed=4, tournament=0.5)
    algo.tell(algo.ask(), b1_line_outcomes([0.0, 0.1, 0.2, 0.3, 0.4, 0.5], [True] * 6))
    x = algo.ask()
    sel = np.random.Generator(np.random.PCG64())
    sel.bit_generator.state = algo.state_dict()["rng"]["selection"]
    pop0 = algo.population.copy()
    info = algo.tell(x, b1_line_outcomes([0.6, 0.7, 0.8, 0.9, 1.0, 50.0], [True] * 6))
    pool = np.concatenate([pop0, x])
    bx = np.r_[[0.0, 0.1, 0.2, 0.3, 0.4, 0.5], [0.6, 0.7, 0.8, 0.9, 1.0, 50.0]]
    gap = np.abs(bx[:, None] - bx[None, :]) + np.diag(np.full(12, np.inf))
    full = {"b1": gap.min(axis=1)}  # k = 1: the distance to the nearest other point
    np.testing.assert_allclose(info["novelty"]["b1"], full["b1"][6:], rtol=1e-12)
    for n in ("b2", "b3", "b5"):
        full[n] = np.full(12, np.nan)
    expected = multi_bc_tournament(full, 6, 0.5, sel)
    np.testing.assert_array_equal(algo.population, pool[expected])
    assert np.sum((algo.population == x[5]).all(axis=1)) >= 2  # row 11 (b1 x = 50) won several times
    with pytest.raises(ValueError, match="tournament"):
        NS(DIM, seed=0, tournament=0.15)


def _restart_generations(impatience: str, g_i: int, last: int) -> list[int]:
    algo = E2R(DIM, seed=0, g_i=g_i, impatience=impatience)
    out = []
    for g in range(1, last + 1):
        if algo._restart_due(g):
            algo._restart(g)
            out.append(g)
    return out


def test_impatience_schedules():
    """Paper (Algorithm 1, ``g % G_I == 0``): restarts at 500, 1000, 1500. qd_grasp's counter
    (incremented at the top of every generation, restart once it exceeds 500, then reset to 0):
    501, 1002, 1503."""
    assert _restart_generations("paper", 500, 1600) == [500, 1000, 1500]
    assert _restart_generations("qd_grasp", 500, 1600) == [501, 1002, 1503]
    # and through ask/tell: g_i = 3 restarts at generation 4 then 8 (init, g1-3, restart, g4-7, restart, g8)
    algo = E2R(DIM, mu=12, lambda_=8, seed=0, g_i=3, g_r=1000, impatience="qd_grasp")
    log: list = []
    run(algo, 11, succeed_after=10**9, log=log)
    assert [len(x) for x in log] == [12, 8, 8, 8, 12, 8, 8, 8, 8, 12, 8]
    assert algo.n_restarts == 2 and algo.config["impatience"] == "qd_grasp"
    with pytest.raises(ValueError, match="impatience"):
        E2R(DIM, seed=0, impatience="500")


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_b1_bounds_clip_the_final_object_position(cls):
    """b1 = (0.5, -0.3, 0.9) and (-0.1, 0.05, -0.4) in a box x [-0.35, 0.35], y [-0.05, 0.3],
    z [-0.2, 0.5] become (0.35, -0.05, 0.5) and (-0.1, 0.05, -0.2); without bounds b1 is unchanged."""
    out = empty_outcomes(2, T)
    out.valid[:] = True
    out.b1[:] = [[0.5, -0.3, 0.9], [-0.1, 0.05, -0.4]]
    out.b2[:] = out.b4[:] = 0.0
    out.b3[:] = out.b5[:] = [0.0, 0.0, 0.0, 1.0]
    out = apply_eligibility(out)
    clipped = cls(DIM, seed=0, b1_bounds=[-0.35, 0.35, -0.05, 0.3, -0.2, 0.5]).descriptors(out)
    plain = cls(DIM, seed=0).descriptors(out)
    name = cls.descriptor_names[0]
    expected = np.array([[0.35, -0.05, 0.5], [-0.1, 0.05, -0.2]])
    np.testing.assert_array_equal(clipped[name][:, :3], expected)  # NS: b1 is the first block of "ns"
    np.testing.assert_array_equal(plain[name][:, :3], out.b1)
    with pytest.raises(ValueError, match="b1_bounds"):
        cls(DIM, seed=0, b1_bounds=[0.0, 1.0, 0.0, 1.0, 1.0, 0.0])


def test_variant_defaults_are_the_papers_and_old_checkpoints_load():
    """Defaults: random archive, no cap, whole-pool multiBCSel, g % G_I, unclipped b1. A checkpoint
    saved before these keywords existed (its config lacks them) loads into a default object, and
    not into one that sets a variant."""
    for cls in (NS, NSMBS, E2R):
        c = cls(DIM, seed=0).config
        assert (c["archive_mode"], c["archive_cap"], c["tournament"], c["b1_bounds"]) == ("random", 0, 0.0, [])
    assert E2R(DIM, seed=0).config["impatience"] == "paper"
    for cls in (NSMBS, E2R):
        state = run(cls(DIM, **SMALL), 3).state_dict()
        for k in cls.LATER_PARAMS:
            state["config"].pop(k)
        cls(DIM, **SMALL).load_state_dict(state)
        with pytest.raises(ValueError, match="another config"):
            cls(DIM, **SMALL, archive_cap=100).load_state_dict(state)


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
def test_state_dict_round_trip_with_the_qd_grasp_variants(cls):
    """The variants' state (a capped archive, tournaments' stream, clipped b1) survives a JSON + npz
    checkpoint: the resumed object asks and selects what the original does."""
    qd = dict(archive_mode="novelty", n_a=4, archive_cap=20, b1_bounds=[-0.5, 0.5, -0.5, 0.5, -0.5, 0.5])
    if cls is not NS:
        qd["tournament"] = 0.15
    if cls is E2R:
        qd["impatience"] = "qd_grasp"
    algo = run(cls(DIM, **SMALL, **qd), 9)
    assert len(algo.archive[algo.descriptor_names[0]]) < 4 * 9  # the cap cut it at least once
    fresh = cls(DIM, **{**SMALL, "seed": 99}, **qd)
    fresh.load_state_dict(json_npz_roundtrip(algo.state_dict()))
    assert_same_future(algo, fresh, 8)
