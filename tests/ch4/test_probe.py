"""The pre-training probe (reap.ch4.probe) and its figure, on tiny synthetic shards.

The shards are written with reap.core.hdf5.write_shard: images show a blob where the
mushroom is relative to the gripper (in the gripper's frame), and the states say the same,
so that what the probe reads from a latent has something to find.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import torch

from reap.ch4 import loops
from reap.ch4.models.vae_bc import load_checkpoint
from reap.ch4.pretraining_figure import make_pretraining_figure
from reap.ch4.probe import (
    TARGETS,
    gripper_frame_offset,
    probe_targets,
    probe_variant,
    r2_scores,
    ridge_fit_predict,
)
from reap.ch4.train import train_variant
from reap.core.hdf5 import write_shard

pytestmark = pytest.mark.numerics

SPEC = {
    "approach": "random_expert",
    "observation": "gray",
    "pretrain_random": True,
    "randomisation": "partial",
    "train": {
        "batch_size": 16,
        "lr": 2e-3,
        "latent_dim": 8,
        "kl_weight": 1.0,
        "hidden": [32],
        "channels": [8, 16, 16],
        "epochs": {"random_vae": 1, "expert_vae": 1, "joint": 2},
        "threads": 1,
        "val_fraction": 0.3,
    },
}
VARIANT = "random_expert-partial-gray"
STEPS = 12


def _episode(rng, kind: str, success: bool) -> dict:
    """One episode whose image is a blob at the mushroom's gripper-frame offset."""
    yy, xx = np.mgrid[0:61, 0:89]
    mushroom = np.array([0.0, 0.0, 0.02])
    start = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(0.05, 0.08)])
    spread = 0.03 if kind == "random" else 0.01
    ee_pos = start + np.linspace(0, 1, STEPS)[:, None] * rng.uniform(-spread, spread, 3)
    ee_yaw = rng.uniform(-0.5, 0.5) + np.linspace(0, -0.4, STEPS)
    offset = gripper_frame_offset(ee_pos, ee_yaw, np.tile(mushroom, (STEPS, 1)))
    cx, cy = 44 + 600 * offset[:, 0], 30 + 600 * offset[:, 1]
    radius = 40.0 + 400 * offset[:, 2]
    blob = np.exp(-((xx[None] - cx[:, None, None]) ** 2 + (yy[None] - cy[:, None, None]) ** 2) / radius[:, None, None])
    gray = (255 * blob).astype(np.uint8)[..., None]
    actions = np.zeros((STEPS, 8), np.float32)
    actions[:, :3] = -10 * offset
    actions[:, 7] = 1.0
    if kind == "random":
        actions[:, :6] = rng.normal(size=(STEPS, 6))
    return {
        "obs": {
            "gray": gray,
            "depth": 255 - gray,
            "ee_pos": ee_pos.astype(np.float32),
            "ee_yaw": ee_yaw.astype(np.float32),
            "finger_force": np.zeros(STEPS, np.float32),
            "mushroom_pos": np.tile(mushroom, (STEPS, 1)).astype(np.float32),
        },
        "actions": actions,
        "rewards": np.zeros(STEPS, np.float32),
        "dones": np.eye(1, STEPS, STEPS - 1, dtype=np.uint8)[0],
        "success": success,
        "episode_seed": [0, 0],
    }


def _shard(path, n, kind, seed, failed=()):
    rng = np.random.default_rng(seed)
    write_shard(path, [_episode(rng, kind, i not in failed) for i in range(n)], {"env_name": "test"}, kind)
    return str(path)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    d = tmp_path_factory.mktemp("probe-shards")
    return {
        # a failed demonstration sits between successful ones: indices count successful episodes only
        "expert": [_shard(d / "e0.hdf5", 6, "expert", 1, failed=(2,)), _shard(d / "e1.hdf5", 4, "expert", 2)],
        "random": [_shard(d / "r0.hdf5", 4, "random", 3)],
    }


@pytest.fixture(scope="module")
def run(shards, tmp_path_factory):
    return train_variant(
        VARIANT, SPEC, shards["random"], shards["expert"], 3, tmp_path_factory.mktemp("run"), track=False
    )


@pytest.fixture(scope="module")
def probed(run, shards, tmp_path_factory):
    out = tmp_path_factory.mktemp("probe") / "probe.json"
    result = probe_variant(run["model_path"], run["metrics_path"], shards["random"], shards["expert"], out)
    return result, out


def _state(model_path, part):
    sd = load_checkpoint(model_path)["state_dict"]
    return {k: v for k, v in sd.items() if k.startswith(f"{part}.")}


def _equal(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# --------------------------------------------------------------------------------------
# The model as the joint stage received it
# --------------------------------------------------------------------------------------


def test_a_run_without_joint_epochs_is_the_full_runs_stages_1_and_2(shards, tmp_path, monkeypatch):
    zero = copy.deepcopy(SPEC)
    zero["train"]["epochs"]["joint"] = 0
    a = train_variant(VARIANT, zero, shards["random"], shards["expert"], 5, tmp_path / "a", track=False)
    b = train_variant(VARIANT, zero, shards["random"], shards["expert"], 5, tmp_path / "b", track=False)
    assert all(_equal(_state(a["model_path"], p), _state(b["model_path"], p)) for p in ("encoder", "decoder", "head"))

    # The full run, its encoder taken as the joint stage starts (when its parameters are gathered).
    received = {}
    original = loops.bc_parameters

    def gather(model):
        received.update({f"encoder.{k}": v.detach().clone() for k, v in model.encoder.state_dict().items()})
        return original(model)

    monkeypatch.setattr(loops, "bc_parameters", gather)
    full = train_variant(VARIANT, SPEC, shards["random"], shards["expert"], 5, tmp_path / "full", track=False)
    assert _equal(received, _state(a["model_path"], "encoder"))
    # the joint stage moves the encoder and the head, and never the decoder
    assert _equal(_state(full["model_path"], "decoder"), _state(a["model_path"], "decoder"))
    assert not _equal(_state(full["model_path"], "encoder"), _state(a["model_path"], "encoder"))
    assert not _equal(_state(full["model_path"], "head"), _state(a["model_path"], "head"))


# --------------------------------------------------------------------------------------
# probe.json
# --------------------------------------------------------------------------------------


def test_probe_json_holds_every_measurement_in_range(probed, run):
    result, out = probed
    written = json.loads(out.read_text())
    assert written == json.loads(json.dumps(result))
    assert (written["variant"], written["seed"], written["approach"], written["randomisation"]) == (
        VARIANT, 3, "random_expert", "partial",
    )  # fmt: skip
    assert written["observation"] == "gray" and written["pretrain_random"] is True
    assert written["hyperparameters"] == {
        "lr": 2e-3, "latent_dim": 8, "kl_weight": 1.0, "batch_size": 16,
        "epochs": {"random_vae": 1, "expert_vae": 1, "joint": 2},
    }  # fmt: skip
    data = written["data"]
    # 9 successful expert episodes (one of 10 failed), 30 % held out as whole episodes
    assert data["n_val_episodes"] == run["data"]["n_val_episodes"] == 3 and data["n_train_episodes"] == 6
    assert (data["n_train_frames"], data["n_val_frames"]) == (6 * STEPS, 3 * STEPS)
    for name in ("vae_stage", "final"):
        m = written["models"][name]
        assert set(m["r2"]) == set(TARGETS) and all(v is None or v <= 1.0 for v in m["r2"].values())
        assert set(m["rmse_mm"]) == {"dx", "dy", "dz"} and all(v >= 0 for v in m["rmse_mm"].values())
        assert 0 <= m["rmse_deg"]["yaw"] <= 180
        assert 0.0 < m["recon_mse_val"] < 1.0
    # the final model keeps stage 2's decoder; its encoder was moved by L_BC
    assert written["reproduction"] == {
        "decoder_max_abs_diff": 0.0,
        "decoder_identical": True,
        "val_split_identical": True,
    }
    assert written["stages"]["joint"]["encoder_relative_change"] > 0
    cov = written["coverage"]
    assert cov["randomisation"] == "partial" and cov["radius_mm"] == 10.0
    assert 0.0 <= cov["val_share_within_radius"] <= 1.0
    assert cov["random"]["n_frames"] == 4 * STEPS and cov["expert"]["n_frames"] == 9 * STEPS
    for q in (cov["random"]["horizontal_mm"], cov["expert"]["dz_mm"], cov["val_nearest_random_mm"]):
        assert q["p10"] <= q["p50"] <= q["p90"]
    assert cov["expert"]["horizontal_mm"]["p10"] >= 0 and cov["expert"]["dz_mm"]["p90"] < 0  # the cap is below
    # the curves are the run's own
    stages = run["stages"]
    assert written["stages"]["joint"]["epochs"] == [
        {k: r[k] for k in ("epoch", "train_bc_loss", "val_bc_loss")} for r in stages["joint"]["epochs"]
    ]
    assert [r["val_vae_loss"] for r in written["stages"]["expert_vae"]["epochs"]] == [
        r["val_vae_loss"] for r in stages["expert_vae"]["epochs"]
    ]
    assert written["stages"]["random_vae"]["skipped"] is False and len(written["stages"]["random_vae"]["epochs"]) == 1
    assert written["stages"]["joint"]["val_bc_loss"] == run["val_bc_loss"]


def test_the_probe_is_deterministic(probed, run, shards, tmp_path):
    result, _ = probed
    again = probe_variant(
        run["model_path"], run["metrics_path"], shards["random"], shards["expert"], tmp_path / "p.json"
    )
    assert again == result


def test_an_expert_only_run_is_probed_against_the_random_trajectories_all_the_same(shards, tmp_path):
    spec = {**SPEC, "approach": "expert_only", "pretrain_random": False}
    run = train_variant("expert_only-partial-gray", spec, [], shards["expert"], 3, tmp_path / "eo", track=False)
    result = probe_variant(
        run["model_path"], run["metrics_path"], shards["random"], shards["expert"], tmp_path / "p.json"
    )
    assert result["stages"]["random_vae"] == {"skipped": True, "epochs": []}
    assert result["reproduction"]["decoder_identical"]
    assert result["coverage"]["random"]["n_frames"] == 4 * STEPS


def test_held_out_episodes_must_be_the_runs(run, shards, tmp_path):
    metrics = json.loads(open(run["metrics_path"]).read())
    val = metrics["data"]["val_episodes"]

    def probe_with(episodes, name):
        path = tmp_path / name
        path.write_text(json.dumps({**metrics, "data": {**metrics["data"], "val_episodes": episodes}}))
        probe_variant(run["model_path"], path, shards["random"], shards["expert"], tmp_path / "p.json")

    with pytest.raises(ValueError, match=r"none\.json: none of its 1 held-out episodes"):
        probe_with([[shards["expert"][0], 99]], "none.json")
    with pytest.raises(ValueError, match=r"some\.json: 1 of its 4 held-out episodes are not"):
        probe_with(val + [[str(tmp_path / "other.hdf5"), 0]], "some.json")
    assert not (tmp_path / "p.json").exists()


def test_the_data_given_must_be_the_runs(run, shards, tmp_path):
    with pytest.raises(ValueError, match="trained on expert data"):
        probe_variant(run["model_path"], run["metrics_path"], shards["random"], shards["expert"][::-1], tmp_path / "p")
    with pytest.raises(ValueError, match="trained on random data"):
        probe_variant(run["model_path"], run["metrics_path"], shards["expert"][:1], shards["expert"], tmp_path / "p")
    with pytest.raises(ValueError, match="no random-trajectory data"):
        probe_variant(run["model_path"], run["metrics_path"], [], shards["expert"], tmp_path / "p")


# --------------------------------------------------------------------------------------
# The targets and the linear probe
# --------------------------------------------------------------------------------------


def test_offsets_are_in_the_grippers_frame():
    # the gripper points along world +y (yaw 90 deg): a mushroom 1 cm further along +y is ahead of it
    offset = gripper_frame_offset([[0.1, 0.2, 0.05]], [math.pi / 2], [[0.1, 0.21, 0.02]])
    np.testing.assert_allclose(offset, [[0.01, 0.0, -0.03]], atol=1e-12)
    targets = probe_targets({"ee_pos": [[0, 0, 0]], "ee_yaw": [0.3], "mushroom_pos": [[0.01, 0, 0]]})
    np.testing.assert_allclose(targets[0, 3:], [math.sin(0.3), math.cos(0.3)])


def test_ridge_recovers_a_linear_function_of_the_latent_and_not_a_shuffled_one():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 8)) * rng.uniform(0.1, 10, 8)  # unequal scales: the probe standardises
    y = x @ rng.normal(size=8) + 0.5 + 0.01 * rng.normal(size=600)
    train, test = slice(0, 400), slice(400, None)
    (r2,) = r2_scores(y[test], ridge_fit_predict(x[train], y[train], x[test]))
    assert r2 > 0.99
    (r2_shuffled,) = r2_scores(y[test], ridge_fit_predict(x[train], rng.permutation(y[train]), x[test]))
    assert r2_shuffled < 0.1
    two = ridge_fit_predict(x[train], np.column_stack([y[train], -y[train]]), x[test])
    assert two.shape == (200, 2) and min(r2_scores(np.column_stack([y[test], -y[test]]), two)) > 0.99
    assert r2_scores(np.ones(5), np.ones(5)) == [None]  # nothing to explain


# --------------------------------------------------------------------------------------
# The config keys
# --------------------------------------------------------------------------------------


def test_probe_config_is_checked_before_anything_runs():
    import yaml

    from reap.chapters import load_and_validate
    from reap.core.config import ConfigError

    from conftest import PROFILES, SCHEMA

    config = yaml.safe_load(PROFILES["smoke"].read_text())
    assert load_and_validate(config, SCHEMA)["ch4"]["probe"]["seed"] in config["seeds"]
    bad = copy.deepcopy(config)
    bad["ch4"]["probe"] = {"seed": 7, "variants": ["random_expert-full-gray", "nope"]}
    with pytest.raises(ConfigError) as info:
        load_and_validate(bad, SCHEMA)
    assert "ch4.probe.variants: 'nope' is not a key of ch4.variants" in info.value.errors
    assert "ch4.probe.seed: 7 is not one of seeds [0]" in info.value.errors
    bad["ch4"]["probe"] = {"seed": 0, "variants": [], "epochs": 3}
    with pytest.raises(ConfigError) as info:
        load_and_validate(bad, SCHEMA)
    text = "\n".join(info.value.errors)
    assert "ch4.probe.epochs: unknown key" in text and "ch4.probe.variants" in text


# --------------------------------------------------------------------------------------
# The figure and the subcommands
# --------------------------------------------------------------------------------------


def _write_eval(root, variant, seed, successes):
    approach, randomisation, observation = variant.split("-")
    path = root / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "chapter": "ch4", "variant": variant, "seed": seed, "approach": approach,
                "randomisation": randomisation, "observation": observation, "episodes": len(successes),
                "episode_seed": 12345, "successes": successes, "success_rate": float(np.mean(successes)),
            }
        )
    )  # fmt: skip
    return path


def test_the_figure_draws_every_variant_as_png_and_pdf(probed, tmp_path):
    result, _ = probed
    probes, evals = [], []
    for i, variant in enumerate(
        ["expert_only-partial-gray", "random_expert-partial-gray", "expert_only-full-gray", "random_expert-full-gray"]
    ):
        approach, randomisation, _ = variant.split("-")
        probe = copy.deepcopy(result)
        probe.update(variant=variant, approach=approach, randomisation=randomisation, pretrain_random=i % 2 == 1)
        probe["coverage"]["randomisation"] = randomisation
        if i == 0:  # a target with nothing to explain on the held-out frames
            probe["models"]["final"]["r2"]["dz"] = None
        path = tmp_path / f"{variant}.json"
        path.write_text(json.dumps(probe))
        probes.append(path)
        evals += [_write_eval(tmp_path, variant, s, [1, 0, 1, int(s == i % 2)]) for s in (0, 1)]
    png, pdf = tmp_path / "fig_4_pretraining.png", tmp_path / "fig_4_pretraining.pdf"
    make_pretraining_figure(probes, evals, png, pdf)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert pdf.read_bytes()[:5] == b"%PDF-"
    with pytest.raises(ValueError, match="no probe.json"):
        make_pretraining_figure([], evals, png, pdf)


def test_the_subcommands_are_declared():
    from reap.cli import build_parser

    args = build_parser().parse_args(
        ["ch4-probe", "--model", "m.pt", "--metrics", "t.json", "--random-data", "r0", "r1", "--expert-data", "e0"]
        + ["--out", "p.json"]
    )
    assert (args.random_data, args.expert_data, args.out) == (["r0", "r1"], ["e0"], "p.json")
    with pytest.raises(SystemExit):  # coverage needs the random trajectories, for every variant
        build_parser().parse_args(["ch4-probe", "--model", "m", "--metrics", "t", "--expert-data", "e", "--out", "p"])
    args = build_parser().parse_args(
        ["ch4-pretraining-figure", "--probes", "a", "b", "--evals", "c", "--out-png", "f.png", "--out-pdf", "f.pdf"]
    )
    assert (args.probes, args.evals) == (["a", "b"], ["c"])
