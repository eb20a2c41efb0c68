"""The rl_zoo3 launcher and the shipped zoo_configs."""

import csv
import json
import signal
import sys
from pathlib import Path

import pytest
import torch as th
import yaml
from stop_signals import signal_once_logged

from sb3_multicritic import MultiCriticPPO
from sb3_multicritic.zoo import default_config
from sb3_multicritic.zoo.__main__ import main

CONFIGS = Path(__file__).resolve().parents[1] / "zoo_configs"
#: (file, algorithm, env id): zoo_configs/<algo>.yml and its variants zoo_configs/<algo>_<variant>.yml
ENTRIES = [
    (path.stem, path.stem.split("_")[0], env_id)
    for path in sorted(CONFIGS.glob("*.yml"))
    for env_id in yaml.safe_load(path.read_text())
]
# A few hundred steps: the entry's own keys, with a small rollout.
SMALL = ["-params", "n_envs:2", "n_steps:128", "batch_size:64", "n_epochs:2"]


@pytest.mark.parametrize(("config", "algo", "env_id"), ENTRIES, ids=[f"{config}-{env_id}" for config, _, env_id in ENTRIES])
def test_every_config_entry_builds_and_trains(tmp_path, config, algo, env_id):
    callbacks = yaml.safe_load((CONFIGS / f"{config}.yml").read_text())[env_id].get("callback")
    if callbacks:  # the entry's own callbacks, a warm start cut to a few steps
        small = [
            {name: {**kwargs, "expert_steps": 64, "n_epochs": 2}} if "BehaviorCloning" in name else {name: kwargs}
            for callback in callbacks
            for name, kwargs in (callback.items() if isinstance(callback, dict) else [(callback, {})])
        ]
        callbacks = [f"callback:{small!r}"]
    main(
        [
            "train",
            "--algo",
            algo,
            "--env",
            env_id,
            "-n",
            "256",
            "-f",
            str(tmp_path),
            "--eval-freq",
            "-1",
            "--seed",
            "0",
            "--conf-file",
            str(CONFIGS / f"{config}.yml"),
            *SMALL,
            *(callbacks or []),
        ]
    )
    zips = list(tmp_path.glob(f"{algo}/*/*.zip"))
    assert len(zips) == 1
    (curve,) = tmp_path.glob(f"{algo}/*/progress.csv")  # the SB3 logger's curve beside the model
    assert int(list(csv.DictReader(curve.open()))[-1]["time/total_timesteps"]) >= 256


def test_shipped_configs_cover_every_env_id():
    import quad_envs

    for algo in ("mcppo", "ppo"):
        entries = yaml.safe_load(default_config(algo).read_text())
        assert set(quad_envs.ENV_IDS) | {"sb3_multicritic/MultiAgentGoal-v0"} <= set(entries)
        assert all(("critic" in entry) == (algo == "mcppo") for entry in entries.values())


def test_train_then_enjoy_then_optimize(tmp_path):
    env_id = "sb3_multicritic/MultiAgentGoal-v0"
    main(["train", "--algo", "mcppo", "--env", env_id, "-n", "512", "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0"])
    (model_zip,) = tmp_path.glob("mcppo/*/*.zip")
    model = MultiCriticPPO.load(model_zip)
    assert model.critic == "multi" and model.n_critics == 2
    main(["enjoy", "--algo", "mcppo", "--env", env_id, "-f", str(tmp_path), "-n", "64", "--no-render"])
    main(
        [
            "optimize",
            "--algo",
            "mcppo",
            "--env",
            env_id,
            "-n",
            "512",
            "--n-trials",
            "2",
            "--n-jobs",
            "1",
            "--sampler",
            "random",
            "--pruner",
            "none",
            "--eval-episodes",
            "2",
            "--n-evaluations",
            "1",
            "-f",
            str(tmp_path / "opt"),
        ]
    )
    reports = list((tmp_path / "opt" / "mcppo").glob("report_*.csv"))
    assert len(reports) == 1 and len(reports[0].read_text().splitlines()) == 3  # header + 2 trials


def test_sigterm_stops_a_training_with_the_model_saved(tmp_path):
    """``kill`` (SIGTERM) during training: rl_zoo3 saves the model trained so far, as on Ctrl-C, and exits cleanly."""
    env_id = "sb3_multicritic/MultiAgentGoal-v0"
    command = [sys.executable, "-m", "sb3_multicritic.zoo", "train", "--algo", "mcppo", "--env", env_id, "-n", "10000000"]
    command += ["-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0", "--num-threads", "1"]
    returncode, err = signal_once_logged(command, tmp_path, "mcppo/*/progress.csv", signal.SIGTERM)
    assert returncode == 0, err
    (model_zip,) = tmp_path.glob("mcppo/*/*.zip")
    assert 0 < MultiCriticPPO.load(model_zip).num_timesteps < 10_000_000
    assert (model_zip.parent / "provenance.json").exists()


def test_unknown_command():
    with pytest.raises(SystemExit, match="usage: python -m sb3_multicritic.zoo"):
        main(["fly"])


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ({"n_timesteps": 100, "critc": "multi"}, r"bad.yml: sb3_multicritic/MultiAgentGoal-v0: unknown key 'critc'"),
        ({"n_timesteps": 100, "n_steps": "many"}, r"n_steps='many' has type str, expected int"),
        ({"n_timesteps": 100, "gamma": True}, r"gamma=True has type bool, expected float"),
        ({"n_timesteps": 100, "critic": "dual"}, r"critic='dual', expected one of \('single', 'hybrid', 'multi', 'shared'\)"),
        (
            {"callback": [{"sb3_multicritic.common.callbacks.BehaviorCloningCallback": {"expert_step": 10}}]},
            r"callback sb3_multicritic.common.callbacks.BehaviorCloningCallback: unknown argument 'expert_step'; "
            r"expected one of "
            r"\['batch_size', 'expert_method', 'expert_steps'",
        ),
        (
            {"callback": "sb3_multicritic.NoSuchCallback"},
            r"callback 'sb3_multicritic.NoSuchCallback' is not an importable class path",
        ),
        ({"info_keys": "is_success"}, r"info_keys='is_success', expected a list of info keys"),
        ({"info_keys": ["is_success"]}, r"info_keys selects .* it needs vectorization_mode: vector_entry_point"),
    ],
)
def test_bad_config_files_are_refused_before_training(tmp_path, entry, match):
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"sb3_multicritic/MultiAgentGoal-v0": entry}))
    with pytest.raises(ValueError, match=match):
        main(
            [
                "train",
                "--algo",
                "mcppo",
                "--env",
                "sb3_multicritic/MultiAgentGoal-v0",
                "--conf-file",
                str(path),
                "-f",
                str(tmp_path),
            ]
        )
    assert not (tmp_path / "mcppo").exists()


def test_unregistered_env_id_or_missing_entry(tmp_path):
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"NoSuchEnv-v9": {"n_timesteps": 10}}))
    with pytest.raises(ValueError, match=r"bad.yml: env id 'NoSuchEnv-v9' is not registered"):
        main(["train", "--algo", "mcppo", "--env", "NoSuchEnv-v9", "--conf-file", str(path)])
    with pytest.raises(SystemExit, match=r"mcppo.yml has no entry for 'CartPole-v1'"):
        main(["train", "--algo", "mcppo", "--env", "CartPole-v1"])


def test_an_entry_with_vectorization_mode_trains_on_the_batched_env(tmp_path, monkeypatch):
    import sb3_multicritic.zoo.manager as manager
    from sb3_multicritic.common.vec_env import GymnasiumVecEnv

    made = []
    original = manager.make_vec_env_from_id

    def recording(*args, **kwargs):
        made.append(original(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(manager, "make_vec_env_from_id", recording)
    main(
        [
            "train",
            "--algo",
            "mcppo",
            "--env",
            "quad_envs/MultiQuadNav-v0",
            "-n",
            "256",
            "-f",
            str(tmp_path),
            "--eval-freq",
            "-1",
            "--seed",
            "0",
            *SMALL,
            "vectorization_mode:'vector_entry_point'",
            "info_keys:['is_success']",
            "callback:None",
        ]
    )
    assert len(made) == 1 and isinstance(made[0], GymnasiumVecEnv) and made[0].num_envs == 2
    assert made[0].info_keys == {"is_success"}
    assert len(list(tmp_path.glob("mcppo/*/*.zip"))) == 1


def _train_a_shared_fleet_entry(tmp_path, n_timesteps: int, folder: str) -> list[str]:
    """Train a 2-agent shared-critic entry of the toy env into ``tmp_path / folder``; return the command's start."""
    env_id = "sb3_multicritic/MultiAgentGoal-v0"
    config = tmp_path / "fleet.yml"
    config.write_text(
        f"{env_id}:\n  n_envs: 2\n  n_timesteps: {n_timesteps}\n  policy: MlpPolicy\n  n_steps: 64\n  batch_size: 64\n"
        '  critic: shared\n  policy_kwargs: "dict(shared_actor=True, net_arch=dict(pi=[16], vf=[16]))"\n'
        "  env_kwargs:\n    n_agents: 2\n"
    )
    common = ["train", "--algo", "mcppo", "--env", env_id, "--conf-file", str(config), "--eval-freq", "-1", "--seed", "0"]
    main([*common, "-f", str(tmp_path / folder)])
    return common


def test_a_trained_agent_continues_on_a_fleet_of_another_size(tmp_path):
    """``-i`` with a model of 2 agents and ``--env-kwargs n_agents:3``: the launcher resizes it (resize_fleet), so
    the shared actor and the shared critic go on (a learning rate of 0 keeps them as they were)."""
    common = _train_a_shared_fleet_entry(tmp_path, 256, "small")
    (small_zip,) = (tmp_path / "small").glob("mcppo/*/*.zip")
    faster = "policy_kwargs:dict(shared_actor=True, net_arch=dict(pi=[16], vf=[16]), fast_tanh=True, slot_chunk_rows=64)"
    main(
        [*common, "-f", str(tmp_path / "large"), "-i", str(small_zip), "--env-kwargs", "n_agents:3"]
        + ["-params", "learning_rate:0.0", faster]
    )
    (large_zip,) = (tmp_path / "large").glob("mcppo/*/*.zip")
    small, large = MultiCriticPPO.load(small_zip), MultiCriticPPO.load(large_zip)
    assert small.n_critics == 2 and large.n_critics == 3 and large.critic == "shared" and large.num_timesteps >= 256
    assert not small.policy.fast_tanh and large.policy.fast_tanh and large.policy.slot_chunk_rows == 64  # the entry's
    (record,) = (tmp_path / "large").glob("mcppo/*/provenance.json")
    trained_with = json.loads(record.read_text())
    assert trained_with["precision"] == "float32" and trained_with["arguments"]["n_critics"] == 3
    assert trained_with["arguments"]["policy_kwargs"]["slot_chunk_rows"] == 64 and "torch" in trained_with["machine"]
    before, after = small.policy.state_dict(), large.policy.state_dict()
    carried = [key for key in before if key != "log_std" and before[key].shape == after[key].shape]
    assert any("value" in key for key in carried) and any("action" in key for key in carried)
    for key in carried:
        assert th.equal(before[key], after[key]), key


def test_a_trained_agent_takes_the_entrys_computation_settings_and_keeps_its_architecture(tmp_path):
    """``-i`` on a fleet of the same size: the entry's ``fast_tanh`` and ``slot_chunk_rows`` are taken, its other
    ``policy_kwargs`` (here a wider network) are not, as rl_zoo3 keeps a trained agent's policy."""
    common = _train_a_shared_fleet_entry(tmp_path, 128, "first")
    (first_zip,) = (tmp_path / "first").glob("mcppo/*/*.zip")
    changed = "policy_kwargs:dict(shared_actor=True, net_arch=dict(pi=[32], vf=[32]), fast_tanh=True, slot_chunk_rows=32)"
    main([*common, "-f", str(tmp_path / "again"), "-i", str(first_zip), "-params", "learning_rate:0.0", changed])
    (again_zip,) = (tmp_path / "again").glob("mcppo/*/*.zip")
    first, again = MultiCriticPPO.load(first_zip), MultiCriticPPO.load(again_zip)
    assert again.policy.fast_tanh and again.policy.slot_chunk_rows == 32 and again.num_timesteps >= 128
    assert again.policy.net_arch == first.policy.net_arch == dict(pi=[16], vf=[16])
    for key, value in first.policy.state_dict().items():
        assert th.equal(value, again.policy.state_dict()[key]), key
