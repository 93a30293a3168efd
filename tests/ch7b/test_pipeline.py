"""Chapter 7b end to end on a tiny scale: demonstrations -> training -> rollouts with the tracker online."""

import json

import numpy as np
import pytest
import torch

from reap.ch7b.analysis import READOUT_KEYS
from reap.ch7b.data import TrackerConfig, generate_ch7b_shard
from reap.ch7b.dataset import GoalWindowBatches, load_goal_demonstrations
from reap.ch7b.evaluate import (
    evaluate_ch7b,
    evaluation_scenes,
    grasp_geometry,
    run_goal_episode,
    scene_digest,
)
from reap.ch7b.figures import make_goal_slot_figure, make_goal_slot_sequence_figure, slot_attention
from reap.ch7b.readout import current_frame_features, held_out_r2, write_goal_readout
from reap.ch7b.records import scenes_digest
from reap.ch7b.scene import GoalSceneConfig
from reap.ch7b.train import load_policy, train_ch7b_pipeline
from reap.sims.xarm.pick import ACTION_DIM, XArmPickConfig, XArmPickEnv

HEAD = {"type": "diffusion", "obs_horizon": 2, "pred_horizon": 8, "action_steps": 4, "down_dims": [16, 32]}
TRAIN = {"epochs": 1, "batch_size": 16, "lr": 1e-3, "weight_decay": 1e-6, "grad_clip": 1.0, "threads": 1}
TRAIN |= {"valid_fraction": 0.5, "val_action_windows": 4}
PIPELINES = {
    "ModifiedDP-coords": {
        "encoder": {"type": "repl", "slots": 3, "layers": 1, "resnet_norm": "group"},
        "goal": {"mode": "coords"},
        "head": {**HEAD, "num_inference_steps": 4},
    },
    "DP-without-frames": {
        "encoder": {"type": "resnet18", "norm": "group"},
        "frames": "blank",
        "goal": {"mode": "drawn"},
        "head": {**HEAD, "num_inference_steps": 4},
    },
}


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch7b_data") / "shard.hdf5"
    generate_ch7b_shard(2, 5, str(path), offsets_per_demo=1)
    return path


@pytest.fixture(scope="module")
def trained(shard, tmp_path_factory):
    out = {}
    for name, model in PIPELINES.items():
        run = tmp_path_factory.mktemp(name)
        out[name] = train_ch7b_pipeline(name, {"model": model, "train": TRAIN}, [shard], 0, run, track=False)
    return out


def test_training_is_seeded_and_writes_a_loadable_policy(shard, trained, tmp_path):
    first = trained["ModifiedDP-coords"]
    again = train_ch7b_pipeline(
        "ModifiedDP-coords",
        {"model": PIPELINES["ModifiedDP-coords"], "train": TRAIN},
        [shard],
        0,
        tmp_path,
        track=False,
    )
    assert first["epochs"] == again["epochs"] and np.isfinite(first["val_action_mse"])
    assert first["data"]["train_demonstrations"] == first["data"]["valid_demonstrations"] == 1
    a, _ = load_policy(first["model_path"])
    b, _ = load_policy(again["model_path"])
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(x, y), name


def test_rollouts_share_their_scenes_and_name_each_outcome(trained, tmp_path):
    evals = {}
    for name, result in trained.items():
        evals[name] = evaluate_ch7b(
            result["model_path"], tmp_path / f"{name}.json", tmp_path / f"{name}.npz",
            trials=2, episode_seed=77, max_seconds=2.0, track=False,
        )  # fmt: skip
    a, b = evals.values()
    assert a["scenes_sha256"] == b["scenes_sha256"]  # every pipeline meets the same scenes
    for summary in evals.values():
        assert len(summary["outcomes"]) == 2 and set(summary["outcomes"]) <= {"picked", "wrong mushroom", "missed"}
        assert summary["success_rate"] + summary["wrong_mushroom_rate"] + summary["missed_rate"] == pytest.approx(1)
        for trial in summary["trial_results"]:
            assert trial["seconds"] <= 2.0 + 1e-6 and trial["policy_steps"] >= 1
            assert trial["closest_xy_mm"] >= 0.0 and "closed_at_step" in trial  # where the gripper went
    written = json.loads((tmp_path / "DP-without-frames.json").read_text())
    assert written["outcomes"] == b["outcomes"] and written["device"] == "cpu"  # where the policy ran
    trace = np.load(tmp_path / "DP-without-frames.npz")
    assert trace["tracked_px"].shape == trace["true_px"].shape and trace["tracked_px"].shape[1] == 2
    again = evaluate_ch7b(
        trained["DP-without-frames"]["model_path"], tmp_path / "again.json", tmp_path / "again.npz",
        trials=2, episode_seed=77, max_seconds=2.0, track=False,
    )  # fmt: skip
    assert again["trial_results"] == b["trial_results"]  # the same seed gives the same rollouts
    # A trial's outcome does not depend on the trials run before it in the job (its policy
    # noise, RepL's and the tracker's rand() restart per trial): trial 1 alone, a round of
    # its own (reap.core.rounds), is trial 1 of the two-trial run, tracked pixels and all.
    alone = evaluate_ch7b(
        trained["ModifiedDP-coords"]["model_path"], tmp_path / "alone.json", None,
        trials=1, episode_seed=77, max_seconds=2.0, track=False, first_trial=1, round_index=1,
    )  # fmt: skip
    assert alone["trial_results"] == [evals["ModifiedDP-coords"]["trial_results"][1]]
    assert alone["scene_sha256"] == evals["ModifiedDP-coords"]["scene_sha256"][1:]


def test_a_repl_pipelines_trace_holds_its_slots_and_recording_them_leaves_the_rollout_unchanged(trained, tmp_path):
    policy, meta = load_policy(trained["ModifiedDP-coords"]["model_path"])
    config = XArmPickConfig(max_seconds=2.0)
    ((layout, _),) = evaluation_scenes(config, GoalSceneConfig(), 5, 1)
    runs = {}
    for with_slots in (False, True):
        env = XArmPickEnv(config)
        try:
            click = evaluation_scenes(config, GoalSceneConfig(), 5, 1)[0][1]
            generator = torch.Generator().manual_seed(int(meta["seed"]))
            runs[with_slots] = run_goal_episode(
                env, policy, layout, click, TrackerConfig(), generator, with_slots=with_slots
            )
        finally:
            env.close()
    plain, recorded = runs[False], runs[True]
    assert "slot_plans" not in plain["trace"]
    # exact: the figure's plans are extra forward passes beside the policy's own (their noise stream
    # restored); both rollouts compute their actions the same way
    np.testing.assert_array_equal(plain["trace"]["tracked_px"], recorded["trace"]["tracked_px"])
    assert plain["outcome"] == recorded["outcome"] and plain["policy_steps"] == recorded["policy_steps"]
    trace = recorded["trace"]
    steps = recorded["policy_steps"]
    assert trace["slot_plans"].shape == (steps, int(np.prod(trace["patch_grid"])), 3)
    assert trace["slot_frames"].shape[0] == steps and trace["slot_caps_px"].shape == (steps, 3, 2)
    np.testing.assert_allclose(trace["slot_plans"].sum(axis=(1, 2)), 1.0, atol=1e-4)  # a transport plan
    np.savez(tmp_path / "t.npz", **trace)
    traces, modes = [tmp_path / "t.npz"] * 2, ["drawn", "coords"]
    fig = make_goal_slot_figure(traces, modes, tmp_path / "a.png", tmp_path / "a.pdf")
    seq = make_goal_slot_sequence_figure(traces, modes, tmp_path / "b.png", tmp_path / "b.pdf", frames=4)
    drawn, coords = fig["slot_attention"]["drawn"], fig["slot_attention"]["coords"]
    assert drawn == coords and 0 <= drawn["target"] + drawn["other"] <= 1
    assert len(seq["steps"]["drawn"]) == min(4, steps)
    for name in ("a.png", "a.pdf", "b.png", "b.pdf"):
        assert (tmp_path / name).stat().st_size > 1000
    with pytest.raises(ValueError, match="slot 3 out of range"):
        make_goal_slot_sequence_figure(traces, modes, tmp_path / "c.png", tmp_path / "c.pdf", slot=3)


def test_slot_attention_counts_best_patches_on_the_target_on_another_cap_or_neither():
    # a 2 x 3 grid of 10-px patches; caps: the target at patch 0's centre, a neighbour at patch 5's
    caps = np.array([[[4.5, 4.5], [24.5, 14.5]]])
    plan = np.zeros((1, 6, 3))
    plan[0, 0, 0] = plan[0, 5, 1] = plan[0, 2, 2] = 1.0  # on the target, on the neighbour, 10 px off both
    trace = {"slot_plans": plan, "slot_caps_px": caps, "patch_grid": np.array([2, 3]), "patch_size": np.array(10)}
    assert slot_attention(trace, radius=5.0) == {"target": 1 / 3, "other": 1 / 3}
    assert slot_attention(trace, radius=15.0) == {"target": 1 / 3, "other": 2 / 3}  # patch 2 is nearer the neighbour


def test_the_scenes_depend_on_the_episode_seed_and_index_only():
    config, scene = XArmPickConfig(), GoalSceneConfig()
    digests = lambda seed, n, first=0: [
        scene_digest(layout) for layout, _ in evaluation_scenes(config, scene, seed, n, first)
    ]  # noqa: E731
    assert digests(3, 4) == digests(3, 4) and digests(3, 4) != digests(4, 4)
    assert digests(3, 2, first=2) == digests(3, 4)[2:]  # a round of scenes 2-3 (reap.core.rounds)
    assert scenes_digest(digests(3, 4)) != scenes_digest(digests(3, 3))


class _PixelSpy:
    """A policy that holds still and keeps the goal pixels it was given at every plan."""

    obs_horizon, proprio_keys, encoder = 1, (), None

    def __init__(self):
        self.pixels = []

    def act(self, rgb, pixels, proprio, generator=None):
        self.pixels.append(pixels[-1].copy())
        return [np.zeros(ACTION_DIM, np.float32)]


@pytest.mark.parametrize("goal_pixel, key", [("tracked", "tracked_px"), ("true", "true_px")])
def test_the_policy_reads_the_tracked_pixel_or_for_diagnosis_the_true_one(goal_pixel, key):
    config = XArmPickConfig(max_seconds=1.0)
    ((layout, click),) = evaluation_scenes(config, GoalSceneConfig(), 5, 1)
    env, spy = XArmPickEnv(config), _PixelSpy()
    try:
        out = run_goal_episode(
            env, spy, layout, click, TrackerConfig(), torch.Generator(), tracker_hz=3, goal_pixel=goal_pixel
        )
    finally:
        env.close()
    np.testing.assert_array_equal(np.stack(spy.pixels), out["trace"][key][: len(spy.pixels)])
    with pytest.raises(ValueError, match="goal_pixel must be one of"):
        run_goal_episode(env, spy, layout, click, TrackerConfig(), torch.Generator(), goal_pixel="clicked")


def test_grasp_geometry_says_where_the_gripper_closed_and_which_cap_was_nearest():
    caps = np.array([[0.0, 0.0, 0.05], [0.08, 0.0, 0.05], [0.0, 0.09, 0.05]])
    tcp = np.array([[0.0, 0.0, 0.30], [0.06, 0.0, 0.20], [0.07, 0.0, 0.07], [0.07, 0.0, 0.30]])
    out = grasp_geometry(tcp, caps, np.array([False, False, True, True]))
    assert out == {
        "closest_xy_mm": 0.0, "closed_at_step": 2, "close_xy_mm": 70.0, "close_z_mm": 20.0, "nearest_at_close": 1,
    }  # fmt: skip
    never = grasp_geometry(tcp, caps, np.zeros(4, bool))
    assert never == {"closest_xy_mm": 0.0, "closed_at_step": None}


def test_a_ridge_readout_scores_a_linear_relation_near_one_and_noise_near_zero():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 20))
    linear = x[:, :2] @ np.array([[1.0, -2.0], [0.5, 1.0]])
    noise = rng.normal(size=(400, 2))
    r2_linear = held_out_r2(x[:300], linear[:300], x[300:], linear[300:])
    r2_noise = held_out_r2(x[:300], noise[:300], x[300:], noise[300:])
    assert min(r2_linear) > 0.99 and max(r2_noise) < 0.1


def policy_slots(model) -> int:
    return load_policy(model)[0].encoder.slots


def test_a_dp_readout_has_no_slots_to_report(shard, trained, tmp_path):
    dp = next(v["model_path"] for k, v in trained.items() if k.startswith("DP-"))
    assert write_goal_readout(dp, [shard], tmp_path / "dp.json", valid_fraction=0.5)["slot_attention"] is None


def test_the_goal_readout_reads_the_features_the_head_is_given(shard, trained, tmp_path):
    model = trained["ModifiedDP-coords"]["model_path"]
    result = write_goal_readout(model, [shard], tmp_path / "readout.json", valid_fraction=0.5)
    assert json.loads((tmp_path / "readout.json").read_text()) == result
    assert result["variant"] == "ModifiedDP-coords/coords" and result["windows"]["valid"] > 0
    assert set(READOUT_KEYS) <= set(result)  # what Table 7.2's notes read
    assert set(result["action_r2"]) == {"v_x", "v_y", "v_z", "v_yaw", "close"}
    assert all(np.isfinite(v) for v in result["target_pixel_r2"].values())
    attention = result["slot_attention"]  # a RepL encoder: where its slots look
    assert len(attention["slot_mass_share_on_target"]) == policy_slots(model)
    assert all(0.0 <= v <= 1.0 for v in attention["slot_mass_share_on_target"])
    assert (
        attention["patch_marginal_on_target_vs_uniform"] > 0 and attention["uniform_share"] == 1 / attention["patches"]
    )
    # a coords pipeline's features hold the current frame's pixel right after the image embedding
    policy, _ = load_policy(model)
    demos = load_goal_demonstrations([shard])
    embedding, pixels, _ = current_frame_features(policy, GoalWindowBatches(demos, policy), windows=6)
    start = policy.encoder.out_features
    assert embedding.shape[1] == result["embedding_dim"]
    np.testing.assert_allclose(embedding[:, start : start + 2], pixels, atol=1e-6)
