"""Chapter-4 training: the three-stage schedule, its outputs, determinism and tracking.

Shards are written here with h5py in the documented robomimic layout, so these tests do
not rely on the data writer.  Reading goes through reap.core.hdf5.load_images_actions
when that module is importable and otherwise through the small reader below, which
follows the same documented contract.
"""

import json

import h5py
import numpy as np
import pytest
import torch

from reap.ch4.models.vae_bc import load_checkpoint, load_policy
from reap.ch4.spec import resolve_spec
from reap.ch4.train import train_variant
from reap.core.tracking import config_hash

pytestmark = pytest.mark.numerics


def _write_shard(path, n_episodes, steps, kind, seed):
    """Episodes whose images encode a position that the expert actions depend on."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:61, 0:89]
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["total"] = n_episodes * steps
        data.attrs["env_args"] = json.dumps({"env_name": "test", "env_kwargs": {}})
        data.attrs["kind"] = kind
        for i in range(n_episodes):
            cx = rng.uniform(10, 79) + np.linspace(0, 5, steps)
            cy = rng.uniform(10, 51) - np.linspace(0, 5, steps)
            blob = np.exp(-((xx[None] - cx[:, None, None]) ** 2 + (yy[None] - cy[:, None, None]) ** 2) / 60.0)
            gray = (255 * blob).astype(np.uint8)
            depth = (255 * (1 - blob)).astype(np.uint8)
            act = np.zeros((steps, 8), np.float32)
            act[:, 0] = (44 - cx) / 44
            act[:, 1] = (30 - cy) / 30
            act[:, 6] = (cy > 30).astype(np.float32)
            act[:, 7] = 1.0
            if kind == "random":
                act[:, :6] = rng.normal(size=(steps, 6))
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = steps
            g.attrs["success"] = kind == "expert"
            g.attrs["episode_seed"] = json.dumps(int(seed * 1000 + i))  # JSON, as write_shard stores it
            obs = g.create_group("obs")
            obs["gray"], obs["depth"] = gray[..., None], depth[..., None]  # (T, H, W, C)
            obs["ee_pos"] = np.zeros((steps, 3), np.float32)
            obs["ee_yaw"] = np.zeros(steps, np.float32)
            obs["finger_force"] = np.zeros(steps, np.float32)
            obs["mushroom_pos"] = np.zeros((steps, 3), np.float32)
            g["actions"] = act
            g["rewards"] = np.zeros(steps, np.float32)
            g["dones"] = np.eye(1, steps, steps - 1, dtype=np.uint8)[0]
    return str(path)


def _read_shards(paths, obs_key):
    images, actions, episode = [], [], []
    n = 0
    for path in paths:
        with h5py.File(path, "r") as f:
            demos = sorted(f["data"], key=lambda k: int(k.split("_")[1]))
            for d in demos:
                g = f["data"][d]
                img = g["obs"][obs_key][:]
                images.append(img[:, None].astype(np.float32) / 255.0)
                actions.append(g["actions"][:].astype(np.float32))
                episode.append(np.full(len(img), n, np.int64))
                n += 1
    return {"images": np.concatenate(images), "actions": np.concatenate(actions), "episode": np.concatenate(episode)}


try:
    from reap.core.hdf5 import load_images_actions as LOAD
except ImportError:
    LOAD = _read_shards


class Recorder:
    def __init__(self):
        self.calls = []

    def __call__(self, paths, obs_key, **kwargs):
        self.calls.append((list(paths), obs_key))
        return LOAD(paths, obs_key, **kwargs)


SPEC = {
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
        "epochs": {"random_vae": 2, "expert_vae": 2, "joint": 4},
        "threads": 1,
        "val_fraction": 0.2,
    },
}


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    d = tmp_path_factory.mktemp("shards")
    return {
        "expert": [_write_shard(d / "e0.hdf5", 6, 10, "expert", 1), _write_shard(d / "e1.hdf5", 4, 10, "expert", 2)],
        "random": [_write_shard(d / "r0.hdf5", 4, 10, "random", 3)],
    }


@pytest.fixture(scope="module")
def run_a(shards, mlflow_uri, tmp_path_factory):
    rec = Recorder()
    out = train_variant(
        "random_expert-partial-gray",
        SPEC,
        shards["random"],
        shards["expert"],
        7,
        tmp_path_factory.mktemp("a"),
        load_fn=rec,
    )
    return out, rec


def _deterministic(metrics):
    return {
        k: v for k, v in metrics.items() if k not in ("timing", "model_path", "metrics_path", "run_id", "provenance")
    }


def test_outputs_and_schedule(run_a):
    out, rec = run_a
    written = json.loads(open(out["metrics_path"]).read())
    assert written["val_bc_loss"] == out["val_bc_loss"]
    stages = written["stages"]
    assert [len(stages[s]["epochs"]) for s in ("random_vae", "expert_vae", "joint")] == [2, 2, 4]
    assert not stages["random_vae"]["skipped"]
    joint = stages["joint"]["epochs"]
    assert [r["epoch"] for r in joint] == [1, 2, 3, 4]
    assert written["val_bc_loss"] == joint[-1]["val_bc_loss"]
    assert written["best_val_bc_loss"] == min(r["val_bc_loss"] for r in joint)
    assert joint[-1]["train_bc_loss"] < joint[0]["train_bc_loss"]  # the head does learn
    for s in ("random_vae", "expert_vae", "joint"):
        assert written["timing"][s]["samples_per_s"] > 0
    data = written["data"]
    # 10 expert episodes of 10 frames, 20 % held out as whole episodes
    assert data["n_val_episodes"] == 2 and data["n_train_episodes"] == 8
    assert data["n_val_frames"] == 20 and data["n_train_frames"] == 80
    assert data["n_random_frames"] == 40
    assert all(
        tuple(s) in {(p, i) for p in written["data"]["expert_paths"] for i in range(6)} for s in data["val_episodes"]
    )
    assert ([p for p, _ in rec.calls], {k for _, k in rec.calls}) == (
        [[e] for e in written["data"]["expert_paths"]] + [written["data"]["random_paths"]],
        {"gray"},
    )

    policy = load_policy(out["model_path"])
    assert policy.obs_key == "gray"
    a = policy.act(np.zeros((61, 89, 1), np.uint8))
    assert a.shape == (8,) and a.dtype == np.float32
    ckpt = load_checkpoint(out["model_path"])
    assert ckpt["meta"]["spec"] == resolve_spec(SPEC)
    # constant desired force (1.0) survives normalisation exactly
    assert float(ckpt["action_mean"][7]) == 1.0 and float(ckpt["action_std"][7]) == 1.0


def test_same_seed_is_bit_identical_and_other_seed_differs(run_a, shards, tmp_path):
    out_a, _ = run_a
    out_b = train_variant(
        "random_expert-partial-gray", SPEC, shards["random"], shards["expert"], 7, tmp_path / "b", load_fn=LOAD
    )
    assert _deterministic(out_a) == _deterministic(out_b)
    sa = load_checkpoint(out_a["model_path"])["state_dict"]
    sb = load_checkpoint(out_b["model_path"])["state_dict"]
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)

    out_c = train_variant(
        "random_expert-partial-gray",
        SPEC,
        shards["random"],
        shards["expert"],
        8,
        tmp_path / "c",
        load_fn=LOAD,
        track=False,
    )
    assert out_c["val_bc_loss"] != out_a["val_bc_loss"]
    sc = load_checkpoint(out_c["model_path"])["state_dict"]
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


def test_expert_only_skips_random_stage(shards, tmp_path):
    rec = Recorder()
    spec = {**SPEC, "pretrain_random": False, "observation": "depth"}
    missing = str(tmp_path / "does-not-exist.hdf5")
    out = train_variant(
        "expert_only-partial-depth", spec, [missing], shards["expert"], 7, tmp_path / "eo", load_fn=rec, track=False
    )
    assert out["stages"]["random_vae"] == {"skipped": True, "epochs": []}
    assert "random_vae" not in out["timing"]
    assert all(missing not in paths for paths, _ in rec.calls)
    assert {k for _, k in rec.calls} == {"depth"}
    assert [len(out["stages"][s]["epochs"]) for s in ("expert_vae", "joint")] == [2, 4]
    assert load_policy(out["model_path"]).obs_key == "depth"


def test_pretraining_without_random_data_is_an_error(shards, tmp_path):
    with pytest.raises(ValueError, match="no random-trajectory data"):
        train_variant("random_expert-partial-gray", SPEC, [], shards["expert"], 0, tmp_path, load_fn=LOAD, track=False)


def test_spec_validation():
    with pytest.raises(ValueError, match="unknown keys in spec.train"):
        resolve_spec({**SPEC, "train": {**SPEC["train"], "learning_rate": 1e-3}})
    with pytest.raises(ValueError, match="observation"):
        resolve_spec({**SPEC, "observation": "rgb"})
    with pytest.raises(ValueError, match="epochs.joint"):
        resolve_spec({**SPEC, "train": {**SPEC["train"], "epochs": {"joint": -1}}})
    r = resolve_spec({"observation": "gray", "pretrain_random": False})
    assert r["train"]["epochs"] == {"random_vae": 10, "expert_vae": 10, "joint": 20}


def test_callback_sees_every_joint_epoch_and_can_stop(shards, tmp_path, mlflow_uri):
    seen = []
    train_variant(
        "v",
        {**SPEC, "pretrain_random": False},
        [],
        shards["expert"],
        1,
        tmp_path / "ok",
        load_fn=LOAD,
        track=False,
        callback=lambda e, v: seen.append((e, v)),
    )
    assert [e for e, _ in seen] == [1, 2, 3, 4] and all(np.isfinite(v) for _, v in seen)

    class TrialPruned(Exception):
        pass

    def prune(epoch, val):
        if epoch == 2:
            raise TrialPruned()

    with pytest.raises(TrialPruned):
        train_variant(
            "pruned-variant",
            {**SPEC, "pretrain_random": False},
            [],
            shards["expert"],
            1,
            tmp_path / "pruned",
            load_fn=LOAD,
            callback=prune,
            job="tune",
        )
    assert not (tmp_path / "pruned" / "model.pt").exists()
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=mlflow_uri)
    exp = c.get_experiment_by_name("reap-ch4")
    runs = c.search_runs([exp.experiment_id], "tags.variant = 'pruned-variant'")
    assert [(r.info.status, r.data.tags["job"]) for r in runs] == [("KILLED", "tune")]


def test_training_is_one_tracked_run(run_a, mlflow_uri):
    from mlflow.tracking import MlflowClient

    out, _ = run_a
    c = MlflowClient(tracking_uri=mlflow_uri)
    r = c.get_run(out["run_id"])
    assert r.info.status == "FINISHED"
    t = r.data.tags
    assert (t["chapter"], t["variant"], t["seed"], t["job"]) == ("ch4", "random_expert-partial-gray", "7", "train")
    assert t["config_hash"] == config_hash(resolve_spec(SPEC))
    assert r.data.params["train.epochs.joint"] == "4" and r.data.params["observation"] == "gray"
    hist = c.get_metric_history(out["run_id"], "joint/val_bc_loss")
    assert [(m.step, m.value) for m in sorted(hist, key=lambda m: m.step)] == [
        (row["epoch"], row["val_bc_loss"]) for row in out["stages"]["joint"]["epochs"]
    ]
    assert len(c.get_metric_history(out["run_id"], "random_vae/train_loss")) == 2
    artifacts = sorted(a.path for a in c.list_artifacts(out["run_id"]))
    assert artifacts == ["model.pt", "spec.json", "train_metrics.json"]
