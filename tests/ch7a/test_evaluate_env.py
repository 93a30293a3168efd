"""evaluate_ch7a closes its robosuite environment however the rollouts end."""

from __future__ import annotations

import contextlib
import json
import types

import pytest

from reap.ch7a import evaluate


class FakeEnv:
    closed = 0

    def close(self):
        FakeEnv.closed += 1


def test_a_failing_rollout_still_closes_the_environment(monkeypatch, tmp_path):
    policy = types.SimpleNamespace(head=None, image_size=16, seed_mesh=lambda seed: None)
    meta = {"seed": 0, "task": "lift", "pipeline": "BeT"}
    obs = {"data": types.SimpleNamespace(attrs={"env_args": json.dumps({"env_name": "Lift"})})}
    monkeypatch.setattr(evaluate, "load_policy", lambda path: (policy, meta))
    monkeypatch.setattr(evaluate, "seed_everything", lambda *a, **k: None)
    monkeypatch.setattr(evaluate, "set_inference_steps", lambda head, steps: steps)
    monkeypatch.setattr(evaluate, "open_readable", lambda path: contextlib.nullcontext(obs))
    monkeypatch.setattr(evaluate, "make_env", lambda *a, **k: FakeEnv())
    # what the observation file records of its demonstrations' origin, where the module reads it
    monkeypatch.setattr(evaluate, "data_source", lambda path: {"kind": "generate"}, raising=False)

    def failing_episode(*a, **k):
        raise RuntimeError("the simulation diverged")

    monkeypatch.setattr(evaluate, "run_episode", failing_episode)
    (tmp_path / "model.pt").write_bytes(b"")  # its digest goes into the record's provenance
    FakeEnv.closed = 0
    with pytest.raises(RuntimeError, match="the simulation diverged"):
        evaluate.evaluate_ch7a(
            tmp_path / "model.pt", tmp_path / "obs.hdf5", tmp_path / "eval.json", tmp_path / "trace.npz",
            episodes=2, episode_seed=1, horizon=5, track=False,
        )  # fmt: skip
    assert FakeEnv.closed == 1
    assert not (tmp_path / "eval.json").exists()
