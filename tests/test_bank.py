"""Scene banks: a seeded reset reads exactly the scene and generator state sampling gives (no simulator).

Banks are built into each test's own directory (``DUAL_RETRIEVAL_BANKS`` or a path),
never into the user cache.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import dual_retrieval_env
from baselines import banks
from baselines.cli import main
from dual_retrieval_env import tgraph
from dual_retrieval_env.bank import settings as bank_settings
from dual_retrieval_env.bank.build import sample_bank, sample_entry, update
from dual_retrieval_env.bank.settings import BANKS_ENV, SAMPLING_CODE, BankSettings, bank_dir
from dual_retrieval_env.bank.source import BankWarning
from dual_retrieval_env.bank.store import BankError, SceneBank, read
from dual_retrieval_env.tgraph import graph as tgraph_graph
from dual_retrieval_env.tgraph import tables as tgraph_tables
from dual_retrieval_env.tgraph.corridor import DEFAULT_GEOMETRY
from dual_retrieval_env.world.scene import DEFAULT_MAX_ATTEMPTS

N = 6
SEEDS = range(4)
PACKAGE = Path(dual_retrieval_env.__file__).parent


@pytest.fixture
def banks_dir(tmp_path, monkeypatch):
    """An empty directory that ``scene_bank="auto"`` reads."""
    monkeypatch.setenv(BANKS_ENV, str(tmp_path))
    return tmp_path


@pytest.fixture
def built(banks_dir):
    """The default settings' bank of :data:`SEEDS` at N = :data:`N`, in :func:`banks_dir`."""
    s = BankSettings(N)
    bank, failed = sample_bank(s, SEEDS, DEFAULT_MAX_ATTEMPTS)
    assert failed == [] and len(bank) == len(SEEDS)
    return update(bank_dir() / s.filename(), bank)


def make(scene_bank="auto", **kw):
    return gym.make("DualRetrieval-v0", n_objects=N, motion="geometric", scene_bank=scene_bank, **kw)


def episode(env, seed: int | None, options=None) -> tuple[str, dict, list]:
    """Where the reset's scene came from, the generator's state after it, and every step's outputs."""
    obs, info = env.reset(seed=seed, options=options)
    source, state = env.unwrapped.scene_source, env.unwrapped.np_random.bit_generator.state
    trace, done = [(obs, info)], False
    while not done:
        # The policy draws from the env's own generator: a wrong state after the reset would show.
        action = int(env.unwrapped.np_random.choice(np.flatnonzero(info["action_mask"])))
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append((obs, reward, terminated, truncated, info))
        done = terminated or truncated
    return source, state, trace


def test_episodes_from_the_bank_are_those_of_sampling(built):
    with_bank, without = make(), make(None)
    for seed in SEEDS:
        a, b = episode(with_bank, seed), episode(without, seed)
        assert (a[0], b[0]) == ("bank", "sampled")
        assert a[1] == b[1], "np_random after the reset"
        assert data_equivalence(a[2], b[2]), f"seed {seed}: observations, rewards or infos differ"
        assert a[2][-1][-1]["metrics"] == b[2][-1][-1]["metrics"]
    # The next unseeded reset continues the same generator in both.
    a, b = episode(with_bank, None), episode(without, None)
    assert a[0] == b[0] == "sampled" and a[1] == b[1] and data_equivalence(a[2], b[2])


def test_seeds_outside_the_bank_unseeded_resets_and_given_scenes_do_not_read_it(built):
    env, plain = make(), make(None)
    a, b = episode(env, len(SEEDS)), episode(plain, len(SEEDS))
    assert a[0] == "sampled" and data_equivalence(a[2], b[2])
    scene = env.reset(seed=0)[1]["scene"]
    assert episode(env, None)[0] == "sampled"
    source, _, trace = episode(env, 1, options={"scene": scene})
    assert source == "given" and trace[0][1]["scene"] == scene


def test_an_env_whose_object_count_changed_samples(built):
    # A curriculum (agents.envs.ObjectCountCurriculum) sets n_objects between episodes: the
    # bank of the old N is not this env's any more.
    env = make(max_objects=N + 2)
    env.unwrapped.n_objects = N + 2
    obs, info = env.reset(seed=0)
    assert env.unwrapped.scene_source == "sampled" and info["scene"].n_objects == N + 2
    env.unwrapped.n_objects = N  # back: the bank is this env's again
    assert env.reset(seed=0)[1]["scene"].n_objects == N and env.unwrapped.scene_source == "bank"
    env.unwrapped.sample_kwargs["min_gap"] += 0.001  # other sampling settings, changed in place
    env.reset(seed=0)
    assert env.unwrapped.scene_source == "sampled"


def test_no_bank_samples_and_a_directory_or_file_can_be_named(built, tmp_path):
    assert episode(make(None), 0)[0] == "sampled"
    path = bank_dir() / BankSettings(N).filename()
    for spec in (path, str(path), path.parent):
        assert episode(make(spec), 1)[0] == "bank", spec
    with pytest.raises(ValueError, match="neither 'auto' nor an existing"):
        make(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="scene_bank must be 'auto', None or a path"):
        make(5)


def test_a_bank_of_other_settings_is_never_used(built, banks_dir):
    other = BankSettings(N, min_gap=0.04)
    bank, _ = sample_bank(other, SEEDS, DEFAULT_MAX_ATTEMPTS)
    assert bank.key != built.key
    # The env of other settings finds no bank of its own, only the default's.
    assert episode(make(min_gap=0.04), 0)[0] == "sampled"
    # A bank of other settings under the name of the env's own is refused, with a warning.
    path = banks_dir / BankSettings(N).filename()
    bank.save(path)
    plain = make(None)
    with pytest.warns(BankWarning, match="holds key"):
        source, _, trace = episode(make(), 2)
    assert source == "sampled" and data_equivalence(trace, episode(plain, 2)[2])
    with pytest.raises(ValueError, match=r"other settings: min_gap=0.04 \(env: 0.03\)"):
        make(path)
    assert episode(make(path, min_gap=0.04), 2)[0] == "bank"


def test_a_bank_of_other_code_or_maps_has_another_key(monkeypatch):
    s = BankSettings(N)
    key = s.key()
    assert BankSettings(N + 1).key() != key and BankSettings(N, shelf={"width": 1.2}).key() != key
    monkeypatch.setattr(bank_settings, "code_digest", lambda: "other code")
    bank_settings._key.cache_clear()
    assert s.key() != key
    monkeypatch.undo()
    bank_settings._key.cache_clear()
    maps = s.maps()
    assert bank_settings._key(s, maps[::-1]) != key


def test_the_code_digest_covers_everything_sampling_imports():
    """Every module of the package that sampling reaches, lazily or not, is in SAMPLING_CODE."""
    covered = {PACKAGE / entry for entry in SAMPLING_CODE}
    todo, seen = [PACKAGE / "sampling.py"], set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        assert any(path == c or c in path.parents for c in covered), path
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dual_retrieval_env."):
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names if a.name.startswith("dual_retrieval_env.")]
            for name in names:
                base = PACKAGE.joinpath(*name.split(".")[1:])
                todo += [p for p in (base.with_suffix(".py"), base / "__init__.py") if p.is_file()]


def _damaged(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2 :] = b"\0" * (len(data) - len(data) // 2)
    path.write_bytes(bytes(data))


def test_a_damaged_bank_warns_and_the_env_samples(built, banks_dir):
    path = banks_dir / BankSettings(N).filename()
    _damaged(path)
    with pytest.warns(BankWarning, match="cannot be read|damaged"):
        source, _, trace = episode(make(), 1)
    assert source == "sampled" and data_equivalence(trace, episode(make(None), 1)[2])
    with pytest.raises(ValueError, match="cannot be read|damaged"):
        make(path)


def test_arrays_that_do_not_match_their_checksum_are_refused(built, tmp_path):
    path = tmp_path / "bank.npz"
    built.save(path)
    with np.load(path) as f:
        arrays = dict(f)
    arrays["objects"] = arrays["objects"] + 1e-9
    np.savez(path, **arrays)
    with pytest.raises(BankError, match="checksum"):
        SceneBank.load(path)


def _tampered(bank: SceneBank, **arrays) -> SceneBank:
    fields = {name: getattr(bank, name) for name in ("seeds", "objects", "target", "attempts", "rng")}
    return SceneBank(bank.settings, bank.key, bank.fingerprint, **{**fields, **arrays})


def test_a_scene_that_took_more_draws_than_the_env_allows_is_sampled(built, banks_dir):
    attempts = built.attempts.copy()
    attempts[1] = DEFAULT_MAX_ATTEMPTS + 1
    _tampered(built, attempts=attempts).save(banks_dir / BankSettings(N).filename())
    env = make()
    assert episode(env, 0)[0] == "bank"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert episode(env, 1)[0] == "sampled"


def test_a_generator_that_starts_elsewhere_is_not_continued(built, banks_dir):
    rng = built.rng.copy()
    rng[2, 1] ^= np.uint64(1)
    _tampered(built, rng=rng).save(banks_dir / BankSettings(N).filename())
    with pytest.warns(BankWarning, match="does not start where"):
        assert episode(make(), 2)[0] == "sampled"


def test_banks_merge_by_seed_and_read_once_per_file_version(built, banks_dir):
    s = BankSettings(N)
    more, _ = sample_bank(s, [7, 2, 5], DEFAULT_MAX_ATTEMPTS)
    path = banks_dir / s.filename()
    first = read(path)
    assert read(path) is first
    merged = update(path, more)
    assert merged.seeds.tolist() == [0, 1, 2, 3, 5, 7]
    assert read(path) is not first and len(read(path)) == 6
    for seed in merged.seeds:
        entry = sample_entry(s, int(seed), DEFAULT_MAX_ATTEMPTS)
        i = merged.index(int(seed))
        assert merged.scene(i) == entry.scene and merged.after(i) == entry.after
    assert merged.index(4) is None and merged.index(8) is None


def test_cli_builds_lists_and_clears_banks(tmp_path, capsys):
    d = ["--dir", str(tmp_path)]
    assert main(["bank", "build", "--n-objects", "5", "6", "--seeds", "3", "--no-progress", *d]) == 0
    out = capsys.readouterr().out
    assert "3 scenes (3 new)" in out and out.count(str(tmp_path)) == 2
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2:5", "--no-progress", *d]) == 0
    assert "5 scenes (2 new)" in capsys.readouterr().out
    # The CLI's bank is the one the env reads.
    assert episode(make(tmp_path), 4)[0] == "bank"
    assert main(["bank", "info", *d]) == 0
    out = capsys.readouterr().out
    assert "2 banks" in out and "seeds 0..4 (5)" in out and out.count("current") == 2
    assert main(["bank", "clear", "--stale", *d]) == 0
    assert "deleted 0 files" in capsys.readouterr().out
    assert main(["bank", "clear", *d]) == 0
    assert "deleted 2 files" in capsys.readouterr().out and banks.listing(tmp_path) == []


def test_cli_workers_build_the_serial_bank(tmp_path, capsys):
    args = ["bank", "build", "--n-objects", "6", "--seeds", "4", "--no-progress"]
    assert main([*args, "--workers", "2", "--dir", str(tmp_path / "pool")]) == 0
    assert main([*args, "--dir", str(tmp_path / "serial")]) == 0
    [pool], [serial] = (banks.listing(tmp_path / d) for d in ("pool", "serial"))
    for name in ("seeds", "objects", "target", "attempts", "rng"):
        assert np.array_equal(getattr(pool.bank, name), getattr(serial.bank, name)), name


def test_cli_bank_settings_name_their_bank_and_bad_input_exits_2(tmp_path, capsys):
    d = ["--dir", str(tmp_path), "--no-progress"]
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2", "--min-gap", "0.04", *d]) == 0
    [f] = banks.listing(tmp_path)
    assert f.bank.settings == BankSettings(6, min_gap=0.04)
    assert main(["bank", "info", "--dir", str(tmp_path)]) == 0
    assert "min_gap=0.04" in capsys.readouterr().out
    for extra, message in [
        (["--seeds", "3:3"], "--seeds 3:3 is empty"),
        (["--seeds", "x"], "--seeds expects K or A:B"),
        (["--radius-range", "0.05", "0.01"], "radius_range must satisfy"),
    ]:
        assert main(["bank", "build", "--n-objects", "6", *extra, *d]) == 2
        assert message in capsys.readouterr().err
    assert main(["bank"]) == 2
    assert "bank needs an action" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main(["bank", "build", "--seeds", "1", "--dir", str(tmp_path / "file" / "x")]) == 2
    assert "cannot write to --dir" in capsys.readouterr().err


def test_a_damaged_bank_is_rebuilt_and_listed_as_damaged(tmp_path, capsys):
    d = ["--dir", str(tmp_path), "--no-progress"]
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2", *d]) == 0
    [f] = banks.listing(tmp_path)
    _damaged(f.path)
    [f] = banks.listing(tmp_path)
    assert f.bank is None and f.error
    assert main(["bank", "info", "--dir", str(tmp_path)]) == 0
    assert "damaged" in capsys.readouterr().out
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2", *d]) == 0
    assert "2 scenes (2 new)" in capsys.readouterr().out
    [f] = banks.listing(tmp_path)
    assert f.current


# -- banks that keep the scenes' T-graph tables ---------------------------------------


def _same_tables(a, b, where: str = "tables") -> None:
    """Field for field, array for array (dtype, shape, layout and values), the memo aside."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and (a.dtype, a.shape) == (b.dtype, b.shape), where
        assert a.flags.c_contiguous == b.flags.c_contiguous and np.array_equal(a, b), where
    elif isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _same_tables(x, y, f"{where}[{k}]")
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            if f.name != "_memo":
                _same_tables(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    else:
        assert a == b, where


@pytest.mark.parametrize(
    "n, shelf",
    [(6, None), (12, None), (20, None), (70, {"width": 2.2})],  # 70 objects: two words per set
)
def test_provided_tables_are_those_the_tgraph_builds(n, shelf):
    env = gym.make("DualRetrieval-v0", n_objects=n, max_objects=n, motion="geometric", shelf=shelf)
    for seed in range(3):
        env.reset(seed=seed)
        base = env.unwrapped.scene.base
        built_tables = tgraph_tables.view(base, DEFAULT_GEOMETRY)[0]
        arrays = tgraph_tables.tables_arrays(built_tables)
        shapes = tgraph_tables.array_shapes(n, base.num_robots, DEFAULT_GEOMETRY)
        assert {k: (a.shape, a.dtype) for k, a in arrays.items()} == shapes
        tgraph.clear_caches()
        tgraph_tables.provide(base, DEFAULT_GEOMETRY, {k: a.copy() for k, a in arrays.items()})
        given = tgraph_tables.view(base, DEFAULT_GEOMETRY)[0]
        assert given is not built_tables
        _same_tables(given, built_tables)


@pytest.fixture
def built_with_tables(built):
    return update(bank_dir() / BankSettings(N).filename(), built.with_tables())


def test_a_bank_with_tables_gives_the_episodes_of_sampling_and_sweeps_nothing(built_with_tables, monkeypatch):
    assert read(bank_dir() / BankSettings(N).filename()).tables is not None
    sweeps, counted = tgraph_graph.sweeps, []
    monkeypatch.setattr(tgraph_graph, "sweeps", lambda *a: counted.append(a) or sweeps(*a))
    with_bank, without = make(), make(None)
    for seed in SEEDS:
        tgraph.clear_caches()
        a = episode(with_bank, seed)
        assert a[0] == "bank" and counted == [], f"seed {seed}: the bank's reset swept its geometry"
        tgraph.clear_caches()
        b = episode(without, seed)
        assert counted, "sampling sweeps (the count works)"
        counted.clear()
        assert a[1] == b[1] and data_equivalence(a[2], b[2]), f"seed {seed}: the episodes differ"
    # Tables provided but not yet viewed are forgotten with the caches: a view then sweeps.
    bank = read(bank_dir() / BankSettings(N).filename())
    tgraph.clear_caches()
    tgraph_tables.provide(bank.scene(0), DEFAULT_GEOMETRY, bank.scene_tables(0))
    tgraph.clear_caches()
    tgraph_tables.view(bank.scene(0), DEFAULT_GEOMETRY)
    assert counted, "tables provided before clear_caches() were still taken"


def test_merging_keeps_tables_and_computes_the_missing_ones(built):
    s = BankSettings(N)
    more, _ = sample_bank(s, [7, 5], DEFAULT_MAX_ATTEMPTS, with_tables=True)
    assert more.tables is not None and built.tables is None
    for merged in (built.merged(more), more.merged(built)):
        assert merged.seeds.tolist() == [0, 1, 2, 3, 5, 7]
        whole = _tampered(merged).with_tables()  # every row's tables computed afresh
        for name, a in merged.tables.items():
            assert np.array_equal(a, whole.tables[name]), name


def test_a_bank_missing_or_misshaping_a_table_array_is_refused(built_with_tables, tmp_path):
    path = tmp_path / "bank.npz"
    built_with_tables.save(path)
    assert SceneBank.load(path).tables.keys() == set(tgraph_tables.ARRAYS)
    with np.load(path) as f:
        arrays = dict(f)
    tampered = {**arrays, "tables_dev": arrays["tables_dev"] + 1e-9}
    np.savez(path, **tampered)
    with pytest.raises(BankError, match="checksum"):
        SceneBank.load(path)
    np.savez(path, **{k: a for k, a in arrays.items() if k != "tables_hop"})
    with pytest.raises(BankError, match="checksum"):  # the checksum covers the tables
        SceneBank.load(path)
    # A record that promises tables the file lacks (its checksum otherwise right).
    plain = _tampered(built_with_tables)
    meta = {**plain.meta(), "tables": True}
    np.savez(path, meta=np.array(json.dumps(meta)), **plain.arrays())
    with pytest.raises(BankError, match="0 of 11 table arrays"):
        SceneBank.load(path)
    bad = dataclasses.replace(built_with_tables, tables={**built_with_tables.tables, "back": np.zeros((4, 1))})
    bad.save(path)
    with pytest.raises(BankError, match="tables back has shape"):
        SceneBank.load(path)


def test_cli_builds_a_bank_with_tables_and_keeps_them(tmp_path, capsys):
    d = ["--dir", str(tmp_path), "--no-progress"]
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2", *d]) == 0
    [f] = banks.listing(tmp_path)
    assert f.bank.tables is None
    # Every seed held: --tables adds the tables alone.
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "2", "--tables", *d]) == 0
    assert "2 scenes (0 new)" in capsys.readouterr().out
    [f] = banks.listing(tmp_path)
    assert f.bank.tables is not None and len(f.bank.tables["walls"]) == 2
    # Seeds added without --tables get theirs too.
    assert main(["bank", "build", "--n-objects", "6", "--seeds", "4", *d]) == 0
    [f] = banks.listing(tmp_path)
    assert len(f.bank) == 4 and len(f.bank.tables["walls"]) == 4
    assert main(["bank", "info", "--dir", str(tmp_path)]) == 0
    assert "current, with tables" in capsys.readouterr().out
    assert episode(make(tmp_path), 3)[0] == "bank"


def test_a_bank_row_that_is_no_valid_scene_warns_and_that_seed_samples(built, banks_dir):
    objects = built.objects.copy()
    objects[1, 1, :2] = objects[1, 0, :2]  # seed 1: two objects on one spot
    tampered = _tampered(built, objects=objects)
    assert tampered.valid.tolist() == [True, False, True, True]
    tampered.save(banks_dir / BankSettings(N).filename())
    env = make()
    assert episode(env, 0)[0] == "bank"
    with pytest.warns(BankWarning, match="invalid scene for seed 1 .*overlap"):
        assert episode(env, 1)[0] == "sampled"


def test_bank_speed_measures_the_three_sources_and_prints_their_table(banks_dir):
    from benchmarks import bank_speed  # importable through pyproject's pytest `pythonpath`

    rows = bank_speed.measure([N], episodes=3, reps=1, workers=1, log=lambda *a: None)
    assert [r["source"] for r in rows] == list(bank_speed.SOURCES)
    sampled, bank, with_tables = rows
    assert sampled["lookup_us"] is None and bank["lookup_us"] > 0 and with_tables["lookup_us"] > 0
    assert with_tables["kb_per_scene"] > 5 * bank["kb_per_scene"] > 0  # the tables dominate the file
    head, body = bank_speed.speed_table(rows)
    assert len(head) == len(body[0]) and [line[1] for line in body] == list(bank_speed.SOURCES)
    assert body[0][3] == "1.00x" and body[0][-1] == ""


def test_the_benchmarks_random_action_draws_as_generator_choice():
    """The throughput harness's cheaper draw gives ``rng.choice(np.flatnonzero(mask))``'s
    actions and leaves the generator where it does, so its episodes are the same."""
    from benchmarks.common import random_action

    masks = np.random.default_rng(1).random((3000, 40)) < np.linspace(0.02, 0.9, 3000)[:, None]
    masks[:, 0] |= ~masks.any(axis=1)  # every mask has a legal action
    mine, theirs = np.random.default_rng(9), np.random.default_rng(9)
    for m in masks:
        assert random_action(m, mine) == int(theirs.choice(np.flatnonzero(m)))
    assert mine.bit_generator.state == theirs.bit_generator.state
