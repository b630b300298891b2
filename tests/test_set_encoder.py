"""The set-encoder allocator: equivariance, padding, the curriculum, training, resuming, the curve, the shipped model."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from extras import require
from tiny_runs import TINY_SET

import dual_retrieval_env  # noqa: F401 - registers the ids

require("sb3_contrib", "rl", module_level=True)  # the RL extra: skip, saying how to install it

import torch  # noqa: E402
from sb3_contrib import MaskablePPO  # noqa: E402

from agents import train  # noqa: E402
from agents.envs import ObjectCountCurriculum, make_env_fn  # noqa: E402
from agents.policy import SHIPPED_MODEL, load_policy  # noqa: E402
from agents.set_encoder import SetAllocatorPolicy  # noqa: E402
from baselines import make_policy  # noqa: E402
from dual_retrieval_env.episode import play_episode  # noqa: E402

M = 10  # object slots of the small envs here


def _obs_after_one_task(n: int = 7, seed: int = 3) -> dict[str, np.ndarray]:
    env = gym.make("DualRetrieval-v1", n_objects=n, max_objects=M, motion="geometric")
    obs, info = env.reset(seed=seed)
    obs, *_ = env.step(int(np.flatnonzero(info["action_mask"])[0]))  # an object out: in_shelf is not all ones
    env.close()
    return obs


def _policy() -> SetAllocatorPolicy:
    env = gym.make("DualRetrieval-v1", n_objects=7, max_objects=M, motion="geometric")
    model = MaskablePPO(
        SetAllocatorPolicy,
        env,
        n_steps=16,
        device="cpu",
        seed=0,
        policy_kwargs=dict(features_extractor_kwargs=dict(d_model=16, n_heads=2, n_layers=2), net_arch=[16]),
    )
    env.close()
    for layer in model.policy.mlp_extractor.modules():  # logits far from uniform, so that equal ones mean something
        if isinstance(layer, torch.nn.Linear):
            torch.nn.init.normal_(layer.weight)
    return model.policy


def _forward(policy: SetAllocatorPolicy, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """The raw logits (before the distribution normalises them), as (robot, object), and the value."""
    x = {k: torch.as_tensor(v)[None] for k, v in obs.items()}
    with torch.no_grad():
        logits = policy.mlp_extractor.forward_actor(policy.extract_features(x))[0].numpy()
        return logits.reshape(2, M), float(policy.predict_values(x)[0, 0])


def _permute(obs: dict[str, np.ndarray], perm: np.ndarray) -> dict[str, np.ndarray]:
    """The same state with the object slots reordered (positions' objects are on axis 0, the rest's last)."""
    return {k: v[perm] if k == "positions" else v[..., perm] if v.shape[-1] == M else v for k, v in obs.items()}


def test_logits_follow_the_object_order_and_the_value_does_not() -> None:
    policy, obs = _policy(), _obs_after_one_task()
    logits, value = _forward(policy, obs)
    assert np.ptp(logits[:, :7]) > 1.0
    for seed in range(3):
        perm = np.r_[np.random.default_rng(seed).permutation(7), np.arange(7, M)]
        permuted, permuted_value = _forward(policy, _permute(obs, perm))
        np.testing.assert_allclose(permuted, logits[:, perm], rtol=1e-4, atol=1e-4)
        assert permuted_value == pytest.approx(value, abs=1e-5)


def test_padding_slots_are_ignored() -> None:
    policy, obs = _policy(), _obs_after_one_task()
    logits, value = _forward(policy, obs)
    noisy = {k: v.copy() for k, v in obs.items()}
    rng = np.random.default_rng(0)
    noisy["positions"][7:] = rng.uniform(-1, 1, (M - 7, 2))
    for key in ("radii", "heights", "in_shelf", "target"):
        noisy[key][7:] = rng.uniform(0, 1, M - 7)
    for key in ("access", "plan_member", "plan_next", "failed"):
        noisy[key][:, 7:] = 1.0
    noisy_logits, noisy_value = _forward(policy, noisy)  # valid = 0 there: no token attends to those slots
    np.testing.assert_allclose(noisy_logits[:, :7], logits[:, :7], rtol=1e-5, atol=1e-5)
    assert noisy_value == pytest.approx(value, abs=1e-6)
    relocated = {k: v.copy() for k, v in obs.items()}
    gone = int(np.flatnonzero((obs["valid"] > 0) & (obs["in_shelf"] == 0))[0])
    relocated["positions"][gone] += 0.3  # a relocated object is masked like padding: only its own logit moves
    others = [i for i in range(7) if i != gone]
    np.testing.assert_allclose(_forward(policy, relocated)[0][:, others], logits[:, others], rtol=1e-5, atol=1e-5)


def test_curriculum_widens_and_prefetched_scenes_follow_it() -> None:
    from stable_baselines3.common.monitor import Monitor

    from agents.batched import TRUSTED_WRAPPERS
    from dual_retrieval_env.vector.env_batch import EnvBatch

    kwargs = {"n_objects": 9, "max_objects": M, "motion": "geometric"}
    fn = make_env_fn(kwargs, env_id="DualRetrieval-v1", curriculum=dict(low=5, high=9, ramp=0.5, seed=1))
    env = fn()
    wrapper = env.env.env  # AllocatorWrapper -> Monitor -> the curriculum
    assert isinstance(wrapper, ObjectCountCurriculum) and wrapper.upper == 5
    wrapper.set_progress(0.25)
    assert wrapper.upper == 7
    wrapper.set_progress(0.9)
    assert wrapper.upper == 9
    env.close()
    with pytest.raises(ValueError, match="max_objects"):
        make_env_fn(kwargs, curriculum=dict(low=5, high=M + 1))()

    def scenes(prefetch: bool) -> list[int]:
        batch = EnvBatch([fn()], prefetch=prefetch, trusted=TRUSTED_WRAPPERS)
        assert batch.can_prefetch == [prefetch]
        batch.call("set_progress", (1.0,))
        [(_, info)] = batch.reset([0], None, [True])
        out = []
        for _ in range(40):
            batch.prefetch()
            [(_, _, terminated, truncated, info)] = batch.step([int(np.flatnonzero(info["action_mask"])[0])])
            if terminated or truncated:
                out.append(info["scene"].n_objects)
                [(_, info)] = batch.reset([None], None, [True])
        batch.close()
        return out

    assert Monitor in TRUSTED_WRAPPERS
    first = scenes(prefetch=True)
    assert first == scenes(prefetch=False) and len(first) >= 4 and set(first) <= set(range(5, 10))


#: A tiny set-policy run on DualRetrieval-v1 with a curriculum (its steps and envs aside).
TINY = dict(
    TINY_SET,
    n_objects=6,
    max_objects=M,
    curriculum=(4, 8),
    n_envs=2,
    n_steps=64,
    batch_size=64,
    n_epochs=2,
    eval_freq=128,
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A few hundred steps of the set policy on two worker envs of DualRetrieval-v1, with a curriculum."""
    out = tmp_path_factory.mktemp("set")
    train(**TINY, timesteps=256, vec_env="batched", checkpoint_freq=128, out=out)
    return out


def test_tiny_set_training_writes_a_model_that_plays_any_n(tiny_run: Path) -> None:
    cfg = json.loads((tiny_run / "config.json").read_text())
    assert cfg["policy"] == "set" and cfg["env_id"] == "DualRetrieval-v1" and cfg["curriculum"] == [4, 8]
    assert cfg["trained_timesteps"] >= 256 and cfg["train_env_kwargs"]["max_objects"] == M
    policy = load_policy(tiny_run)
    for n, slots in ((5, None), (8, M)):  # fewer slots than the model's are padded
        env = gym.make("DualRetrieval-v1", n_objects=n, max_objects=slots, motion="geometric")
        log = play_episode(env, policy, 123)
        env.close()
        assert log.invalid == 0 and log.metrics["success"] and policy.stats["repaired"] == 0


def test_resume_continues_the_run_and_its_evaluations(tiny_run: Path) -> None:
    before = np.load(tiny_run / "eval" / "evaluations.npz")["timesteps"].tolist()
    cfg = json.loads((tiny_run / "config.json").read_text())
    train(**TINY, timesteps=384, vec_env="dummy", checkpoint_freq=0, out=tiny_run, resume=True)
    after = json.loads((tiny_run / "config.json").read_text())
    assert after["resumed_timesteps"] == cfg["trained_timesteps"] and after["trained_timesteps"] >= 384
    steps = np.load(tiny_run / "eval" / "evaluations.npz")["timesteps"].tolist()
    assert steps[: len(before)] == before and steps[-1] > before[-1]


def test_plot_command_draws_the_curve_with_the_levels(tiny_run: Path) -> None:
    from agents.train import main

    assert main(["--plot", str(tiny_run)]) == 0
    assert (tiny_run / "learning_curve.png").stat().st_size > 1000
    levels = json.loads((tiny_run / "eval" / "baselines.json").read_text())
    assert set(levels["makespan"]) == {"search", "makespan"} and levels["evaluation"]["episodes"] == 2
    assert main(["--plot", str(tiny_run / "nope")]) == 2


def test_preset_sets_the_recipe_and_flags_override_it() -> None:
    import argparse

    from agents.train import add_arguments, config_from_args

    parser = add_arguments(argparse.ArgumentParser())
    config = config_from_args(parser.parse_args(["--preset", "set-encoder", "--timesteps", "100"]))
    assert (config.policy, config.env_id, config.curriculum, config.max_objects) == (
        "set",
        "DualRetrieval-v1",
        (8, 20),
        32,
    )
    assert config.timesteps == 100 and config.envs_per_worker == 2
    old = config_from_args(parser.parse_args([]))
    assert (old.policy, old.env_id, old.curriculum, old.n_objects) == ("mlp", "DualRetrieval-v0", None, 12)
    with pytest.raises(ValueError, match="max_objects"):
        config.__class__(curriculum=(4, 20), max_objects=16).validate()


def test_shipped_model_loads_by_name_and_plays_without_invalid_actions() -> None:
    assert SHIPPED_MODEL.is_file() and SHIPPED_MODEL.with_suffix(".json").is_file()
    assert SHIPPED_MODEL.stat().st_size < 1_000_000
    policy = make_policy("ppo")
    assert policy.path == SHIPPED_MODEL and policy.pads and policy.config["policy"] == "set"
    for n in (12, 24):
        env = gym.make("DualRetrieval-v1", n_objects=n, motion="geometric")  # n slots: padded to the model's
        log = play_episode(env, policy, 7)
        env.close()
        assert log.invalid == 0 and log.metrics["success"] and policy.stats["repaired"] == 0


def test_shipping_drops_the_optimiser_state(tiny_run: Path, tmp_path: Path) -> None:
    from agents.shipping import ship_model

    path = ship_model(tiny_run / "model.zip", tmp_path / "m.zip")
    assert path.stat().st_size < (tiny_run / "model.zip").stat().st_size
    assert json.loads(path.with_suffix(".json").read_text())["shipped_from"].endswith("model.zip")
    assert load_policy(path).config["policy"] == "set"


def test_benchmark_pairs_the_shipped_model_with_the_planners(tmp_path: Path) -> None:
    from agents.benchmark import main

    out = tmp_path / "b"
    args = ["--baselines", "search", "distance", "--n-objects", "6", "--episodes", "2", "--motion", "geometric"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "learner.json").read_text())
    assert {(t["policy"], t["invalid_actions"]) for t in report["outcomes"]} == {
        ("ppo", 0),
        ("search", 0),
        ("distance", 0),
    }
    assert {c["other"] for c in report["paired"]} == {"search", "distance"} and report["paired"][0][
        "reference"
    ] == "ppo"
    assert "sign test" in (out / "learner.md").read_text()
    assert main(["--report-only", "--out", str(tmp_path / "empty")]) == 2


def test_benchmark_takes_the_planners_from_a_bench_of_the_same_instances(tmp_path: Path) -> None:
    from agents.benchmark import main
    from baselines import cli

    common = ["--n-objects", "6", "--episodes", "2", "--motion", "geometric", "--no-progress"]
    planners = tmp_path / "planners"
    assert (
        cli.main(
            [
                "bench",
                "--policies",
                "search",
                "distance",
                "--env-id",
                "DualRetrieval-v1",
                "--out",
                str(planners),
                *common,
            ]
        )
        == 0
    )
    out = tmp_path / "learner"
    argv = ["--baselines", "search", "distance", "--baselines-from", str(planners), "--out", str(out), *common]
    assert main(argv) == 0
    report = json.loads((out / "learner.json").read_text())
    assert {c["other"] for c in report["paired"]} == {"search", "distance"}
    assert report["baselines_from"] == str(planners)
    ran = {r.split(",")[0] for r in (out / "episodes.csv").read_text().splitlines()[1:]}
    assert ran == {"ppo"}  # the planners did not run again
    # another bench's planners (other instances) are refused, naming what differs
    other = ["--baselines", "search", "--baselines-from", str(planners), "--seed", "1", "--out", str(tmp_path / "o")]
    assert main([*other, *common]) == 2 and not (tmp_path / "o").exists()  # refused before running
    # as is a bench without one of the baselines
    lacking = ["--baselines", "search", "greedy", "--baselines-from", str(planners), "--out", str(tmp_path / "g")]
    assert main([*lacking, *common]) == 2 and not (tmp_path / "g").exists()


def test_learning_benchmark_prints_the_record_and_the_paired_tables(capsys: pytest.CaptureFixture[str]) -> None:
    from benchmarks import learning

    assert learning.main(["--episodes", "1", "--n-objects", "6"]) == 0
    out = capsys.readouterr().out
    assert "| set | DualRetrieval-v1 |" in out and "| 6 | makespan | 1 |" in out and "| 6 | search | 1 |" in out
    record = {**learning.shipped_record(), "imitation": {"expert": "makespan", "episodes": 5, "accuracy": 0.5}}
    assert "makespan, 5 episodes, accuracy 0.500" in learning.record_table(record)[1][0]
