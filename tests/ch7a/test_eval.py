"""Chapter 7a's rollouts, Table 7.1, the slot figures and the non-inferiority finding."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from reap.ch7a.analysis import make_slot_figure, make_slot_sequence_figure, make_table
from reap.ch7a.env import CAMERAS, env_args, make_env
from reap.ch7a.evaluate import episode_seeds, evaluate_ch7a, run_episode
from reap.ch7a.experts import make_expert
from reap.ch7a.train import train_ch7a_pipeline
from reap.core.findings import Within, evaluate_findings
from reap.core.slots import top_patches

from .specs import PIPELINES, SIZE, TRAIN


@pytest.fixture(scope="module")
def trained(obs_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("ch7a_eval")
    models = {}
    for name, model in PIPELINES.items():
        train_ch7a_pipeline("lift", name, {"model": model, "train": TRAIN}, obs_file, 0, d / name, track=False)
        models[name] = d / name / "model.pt"
    return obs_file, d, models


def _evaluate(obs, d, model, tag, episodes=2, horizon=6):
    out = d / tag
    record = evaluate_ch7a(
        model, obs, out / "eval.json", out / "trace.npz", episodes=episodes, episode_seed=5,
        horizon=horizon, num_inference_steps=4, track=False,
    )  # fmt: skip
    return record, dict(np.load(out / "trace.npz"))


def test_every_pipeline_starts_from_the_same_states_and_a_seed_repeats_its_rollouts(trained):
    obs, d, models = trained
    bet, bet_trace = _evaluate(obs, d, models["BeT"], "bet")
    dp, dp_trace = _evaluate(obs, d, models["ModifiedDP"], "dp")
    again, _ = _evaluate(obs, d, models["ModifiedDP"], "dp_again")
    assert bet["initial_state_sha256"] == dp["initial_state_sha256"]
    assert len(set(dp["initial_state_sha256"])) == 2  # two episodes, two different scenes
    assert (again["successes"], again["steps"]) == (dp["successes"], dp["steps"])
    assert json.loads((d / "dp" / "eval.json").read_text())["success_rate"] == dp["success_rate"]
    for cam in ("agentview_image", "robot0_eye_in_hand_image"):
        assert dp_trace[f"frames_{cam}"].shape == (dp["steps"][0], SIZE, SIZE, 3)
        plan = dp_trace[f"plan_{cam}"]
        assert plan.shape == (dp["steps"][0], (SIZE // 7) ** 2, 4)
        np.testing.assert_allclose(plan.sum(axis=(1, 2)), 1.0, atol=1e-4)  # a transport plan
    assert not any(k.startswith("plan_") for k in bet_trace)  # ResNet18 has no slots


def test_an_episodes_policy_noise_restarts_whatever_ran_before_it(trained):
    # reap.core.rounds: episode i's noise is a function of (model seed, i) only, so a round of
    # episodes gives what one job gives: DP's sampling generator and RepL's tie-breaking streams
    from reap.ch7a.evaluate import restart_policy_noise
    from reap.ch7a.train import load_policy
    from reap.core.nn.repl import RePLModule

    policy, meta = load_policy(trained[2]["ModifiedDP"])
    streams = lambda: [e.generator.get_state() for e in policy.encoders.values() if isinstance(e, RePLModule)]  # noqa: E731
    fresh = restart_policy_noise(policy, meta["seed"], 3).get_state(), streams()
    for e in policy.encoders.values():  # what earlier episodes leave behind
        if isinstance(e, RePLModule):
            torch.randn(5, generator=e.generator)
    again = restart_policy_noise(policy, meta["seed"], 3).get_state(), streams()
    assert torch.equal(fresh[0], again[0]) and all(torch.equal(a, b) for a, b in zip(fresh[1], again[1], strict=True))
    other = restart_policy_noise(policy, meta["seed"], 4).get_state()
    assert not torch.equal(fresh[0], other) and fresh[1]


class _ExpertPolicy:
    """The scripted expert behind the policy interface: the task's success check must see it succeed."""

    obs_horizon = 1

    def __init__(self, env):
        self.env, self.expert = env, None

    def act(self, images, proprio, generator=None):
        if self.expert is None:
            self.expert = make_expert("lift", self.env, np.random.default_rng(0))
        return self.expert.act(self.env)[None]


def test_an_episode_succeeds_by_the_tasks_own_check_and_fails_at_the_horizon():
    env = make_env(env_args("Lift"), cameras=CAMERAS, image_size=16)
    seed = episode_seeds(5, 1)[0]
    done = run_episode(env, _ExpertPolicy(env), seed, horizon=400, generator=None)
    short = run_episode(env, _ExpertPolicy(env), seed, horizon=10, generator=None)
    env.close()
    assert done["success"] and done["steps"] < 400
    assert not short["success"] and short["steps"] == 10


def _eval(path, task, pipeline, seed, successes, starts=None):
    record = {
        "chapter": "ch7a", "task": task, "pipeline": pipeline, "variant": f"{task}/{pipeline}", "seed": seed,
        "episode_seed": 5, "successes": successes, "success_rate": float(np.mean(successes)),
        "initial_state_sha256": starts or [str(i) for i in range(len(successes))], "inference_ms_mean": 1.0,
    }  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    return path


def test_table_7_1_pairs_each_repl_pipeline_with_its_twin(tmp_path):
    bet = [1, 1, 1, 1, 0, 1, 1, 1, 0, 1]
    mod = [1, 0, 1, 1, 0, 1, 0, 1, 0, 1]
    paths = [
        _eval(tmp_path / f"lift/{p}/seed{s}/eval.json", "lift", p, s, outcomes)
        for s in (0, 1)
        for p, outcomes in (("BeT", bet), ("ModifiedBeT", mod))
    ]
    rows = make_table(paths, tmp_path / "t.csv", tmp_path / "t.md", tasks=["lift"])
    by = {r["pipeline"]: r for r in rows}
    assert by["BeT"]["success_mean"] == pytest.approx(0.8) and by["BeT"]["thesis_success"] == 1.0
    assert by["BeT"]["ci95_low"] < 0.8 < by["BeT"]["ci95_high"]
    m = by["ModifiedBeT"]
    assert m["twin"] == "BeT" and m["twin_difference"] == pytest.approx(-0.2)
    assert (m["mcnemar_only_this"], m["mcnemar_only_twin"]) == (0, 4)  # 2 discordant episodes x 2 seeds
    # the two episodes differ the same way in both seeds: two scenes' signs, 2 of 4 patterns as extreme
    assert m["paired_p"] == pytest.approx(0.5)
    md = (tmp_path / "t.md").read_text()
    assert "ModifiedBeT − BeT" in md and "| BeT | 80 ± 0% (" in md and "100%" in md


def test_table_7_1_refuses_evaluations_from_different_initial_states(tmp_path):
    paths = [
        _eval(tmp_path / "a.json", "lift", "BeT", 0, [1, 0], ["x", "y"]),
        _eval(tmp_path / "b.json", "lift", "ModifiedBeT", 0, [1, 0], ["x", "z"]),
    ]
    with pytest.raises(ValueError, match="same initial states"):
        make_table(paths, tmp_path / "t.csv", tmp_path / "t.md")


def _trace(path, steps=5, side=4, slots=4, repl=True):
    rng = np.random.default_rng(0)
    arrays = {"patch_grid": np.array([side, side]), "patch_size": np.array(7 if repl else 0)}
    for cam in ("agentview_image", "robot0_eye_in_hand_image"):
        arrays[f"frames_{cam}"] = rng.integers(0, 255, (steps, 7 * side, 7 * side, 3), dtype=np.uint8)
        if repl:
            plan = rng.random((steps, side * side, slots))
            arrays[f"plan_{cam}"] = plan / plan.sum(axis=(1, 2), keepdims=True)
    np.savez(path, **arrays)
    return path


def test_the_slot_figures_draw_each_slots_top_patches(tmp_path):
    plan = np.zeros((6, 2))
    plan[[4, 1, 3], 0] = [0.5, 0.3, 0.1]
    assert top_patches(plan, 0, 3).tolist() == [4, 1, 3]
    trace = _trace(tmp_path / "trace.npz")
    chosen = make_slot_figure(trace, tmp_path / "f.png", tmp_path / "f.pdf", task="lift")
    assert chosen["step"] == 2 and len(chosen["patches"]) == 8 and all(len(v) == 3 for v in chosen["patches"].values())
    steps = make_slot_sequence_figure(trace, tmp_path / "s.png", tmp_path / "s.pdf", frames=3)
    assert steps["steps"] == [0, 2, 4]
    for name in ("f.png", "f.pdf", "s.png", "s.pdf"):
        assert (tmp_path / name).stat().st_size > 1000
    with pytest.raises(ValueError, match="RepL"):
        make_slot_figure(
            _trace(tmp_path / "resnet.npz", repl=False), tmp_path / "g.png", tmp_path / "g.pdf", task="lift"
        )


@pytest.mark.parametrize(
    ("modified", "twin", "verdict"),
    [
        ([1] * 40, [1] * 40, "holds"),
        ([0] * 40, [1] * 40, "reversed"),
        ([1] * 37 + [0] * 3, [1] * 40, "unresolved"),
        ([0] * 40, [0] * 40, "unresolved"),
    ],
)
def test_the_non_inferiority_finding_judges_against_the_margin(tmp_path, modified, twin, verdict):
    paths = [
        _eval(tmp_path / f"ch7a/lift/{p}/seed{s}/eval.json", "lift", p, s, o)
        for s in (0, 1, 2)
        for p, o in (("BeT", twin), ("ModifiedBeT", modified))
    ]
    finding = Within("5", "ch7a", "7.1", "claim", "lift/ModifiedBeT", "lift/BeT", 0.10, 0.94, 1.0)
    (row,) = evaluate_findings([finding], paths)
    assert row["verdict"] == verdict and row["margin"] == 0.10


def test_tuning_bet_bins_writes_tuned_yaml_that_training_applies(obs_file, tmp_path, mlflow_uri):
    from reap.ch7a.tune import apply_ch7a_params, tune_ch7a_pipeline

    spec = {"model": PIPELINES["BeT"], "train": TRAIN}
    tuned = tune_ch7a_pipeline(
        variant="BeT",
        spec=spec,
        space={"head.n_bins": {"type": "int", "low": 2, "high": 6, "step": 2}},
        tune_cfg={"n_trials": 2, "seed": 0, "pruner": "none", "storage": f"sqlite:///{tmp_path / 'optuna.db'}"},
        out_yaml=str(tmp_path / "tuned.yaml"),
        summary_dir=str(tmp_path / "s"),
        task="lift",
        obs_path=obs_file,
    )
    assert tuned["objective"] == "val_action_mse" and set(tuned["params"]) == {"model.head.n_bins"}
    assert tuned["variant"] == "lift-BeT" and tuned["best_value"] > 0
    assert (tmp_path / "s" / "summary.json").is_file() and (tmp_path / "s" / "history.png").is_file()
    bins = apply_ch7a_params(spec, tuned["params"])["model"]["head"]["n_bins"]
    assert bins == tuned["params"]["model.head.n_bins"] in (2, 4, 6)
