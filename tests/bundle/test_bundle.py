"""Deployment bundles: export, the sha256 check, parity with the eager policy, and a runner
that needs neither torch nor reap.  An untrained tiny ConvVQDense (random weights, real VQ
codebook) is enough: parity and integrity do not depend on training."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from reap.bundle import runner as bundle_runner
from reap.bundle.export import BundleExportError, export_bundle
from reap.bundle.verify import verify
from reap.ch5.evaluate import evaluate_ch5
from reap.ch5.models import build_policy, save_checkpoint, variant_spec
from reap.sims.xarm.proprio import proprio_features

SMALL = {"encoder": {"channels": [4, 2]}, "head": {"hidden": [16]}}
pytestmark = [pytest.mark.usefixtures("one_torch_thread"), pytest.mark.numerics]


FIT_ACTIONS = np.random.default_rng(0).normal(size=(64, 5))  # normalised training actions


def _checkpoint(path, variant="ConvVQDense", over=SMALL):
    policy = build_policy(variant_spec(variant, over), fit_actions=FIT_ACTIONS)
    policy.set_action_stats(np.full(5, 0.01), np.full(5, 0.02))
    policy.set_proprio_stats(np.full(policy.proprio_dim, 0.1), np.full(policy.proprio_dim, 0.5))
    save_checkpoint(path, policy, meta={"variant": variant, "provenance": {"git_commit": "abc123"}})
    return path


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("bundle")
    model = _checkpoint(d / "model.pt")
    eval_json = d / "eval.json"
    evaluate_ch5(
        "ConvVQDense", str(model), 2, 77, str(eval_json), str(d / "trace.npz"), str(d / "emb.npz"), 0,
        max_seconds=3.0, latency_repeats=2, track=False,
    )  # fmt: skip
    out = d / "bundles" / "ch5" / "ConvVQDense" / "seed0"
    manifest = export_bundle(model, eval_json, out, "ch5/ConvVQDense/seed0", parity_episodes=2, parity_seconds=2.0)
    return out, manifest, model, eval_json


def test_the_bundle_holds_the_graphs_the_recorded_observations_and_a_hashed_manifest(bundle):
    out, manifest, _, eval_json = bundle
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["SHA256SUMS", "manifest.json", "policy.onnx", "policy.ts", "parity.npz", "README.md", "runner.py",
         "xarm_driver.py"]
    )  # fmt: skip
    assert set(manifest["files"]) == {
        "policy.onnx",
        "policy.ts",
        "parity.npz",
        "README.md",
        "runner.py",
        "xarm_driver.py",
    }
    assert manifest["observation"]["image"]["shape"] == [56, 84, 3] and manifest["control_hz"] == 3.0
    assert manifest["observation"]["proprio"]["features"] == ["z", "sin(yaw)", "cos(yaw)", "grip"]
    evaluation = json.loads(eval_json.read_text())
    assert (
        manifest["evaluation"]["success_rate"] == evaluation["success_rate"] and manifest["evaluation"]["trials"] == 2
    )
    assert manifest["provenance"]["git_commit"] == "abc123"
    assert manifest["observation"]["image"]["intrinsics"]["fy"] > 0
    assert "ch5/ConvVQDense/seed0" in (out / "README.md").read_text()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no half-written sibling left


def test_the_runner_reproduces_the_trained_policys_commands(bundle):
    out, manifest, _, _ = bundle
    parity = bundle_runner.replay_parity(out)
    assert parity["observations"] == 12  # two 2 s trials at 3 Hz
    assert parity["max_abs_error"] <= manifest["parity"]["tolerance"]


def test_the_torchscript_graph_gives_the_same_commands(bundle):
    import torch

    out = bundle[0]
    graph = torch.jit.load(str(out / "policy.ts"))
    with np.load(out / "parity.npz") as data:
        rgb, actions = data["rgb"][:3], data["actions"][:3]
        obs = [{k: data[k][i] for k in ("ee_pos", "ee_yaw", "grip")} for i in range(3)]
    keys = ["z", "yaw", "grip"]
    for i in range(3):
        frames = torch.from_numpy(rgb[i : i + 1].astype(np.float32).transpose(0, 3, 1, 2) / 255.0)[None]
        proprio = torch.from_numpy(bundle_runner.proprio_features(obs[i], keys))[None, None]
        with torch.no_grad():
            np.testing.assert_allclose(graph(frames, proprio)[0, 0].numpy(), actions[i], atol=1e-4)


def test_the_runners_features_are_the_simulators(bundle):
    rng = np.random.default_rng(3)
    for _ in range(5):
        obs = {"ee_pos": rng.normal(size=3), "ee_yaw": rng.normal(size=1) * 4, "grip": rng.random(1)}
        expected = proprio_features(obs["ee_pos"], obs["ee_yaw"], obs["grip"], ["z", "yaw", "grip"])
        np.testing.assert_allclose(bundle_runner.proprio_features(obs, ["z", "yaw", "grip"]), expected, atol=1e-6)


def test_a_tampered_file_is_refused_naming_it(bundle, tmp_path):
    import shutil

    out = bundle[0]
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    with open(copy / "policy.onnx", "r+b") as fh:
        fh.seek(100)
        byte = fh.read(1)
        fh.seek(100)
        fh.write(bytes([byte[0] ^ 0xFF]))
    with pytest.raises(bundle_runner.BundleError, match=r"policy\.onnx: sha256 .* does not match"):
        bundle_runner.PolicyRunner(copy)
    (copy / "parity.npz").unlink()
    with pytest.raises(bundle_runner.BundleError, match=r"parity\.npz: listed in SHA256SUMS but missing"):
        bundle_runner.verify_bundle(copy)


def _copy(bundle, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(bundle[0], copy)
    return copy


def _reseal(copy, also=()):
    """SHA256SUMS rewritten over the files it lists (and ``also``) as they are now: what someone
    who rewrites every file of a bundle, SHA256SUMS too, would leave."""
    if not (copy / "SHA256SUMS").exists():
        return
    names = [line.split("  ", 1)[1] for line in (copy / "SHA256SUMS").read_text().splitlines()]
    sums = {n: bundle_runner.sha256_file(copy / n) for n in [*names, *also]}
    (copy / "SHA256SUMS").write_text(bundle_runner.checksums_text(sums))


def _edit_manifest(copy, edit, reseal=False):
    manifest = json.loads((copy / "manifest.json").read_text())
    edit(manifest)
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    if reseal:
        _reseal(copy)


def test_sha256sums_covers_every_file_the_manifest_included(bundle):
    out, manifest = bundle[0], bundle[1]
    lines = (out / "SHA256SUMS").read_text().splitlines()
    sums = {name: digest for digest, name in (line.split("  ") for line in lines)}
    assert sums == {**manifest["files"], "manifest.json": bundle_runner.sha256_file(out / "manifest.json")}
    assert set(sums) == {p.name for p in out.iterdir()} - {"SHA256SUMS"}
    assert bundle_runner.Bundle(out).digest == bundle_runner.bundle_digest(out)


def _set(path, value):
    def edit(manifest):
        *parents, last = path.split(".")
        node = manifest
        for part in parents:
            node = node[part]
        node[last] = value(node[last]) if callable(value) else value

    return edit


MANIFEST_EDITS = {
    "files deleted": lambda m: m.pop("files"),
    "model.onnx -> an unlisted evil.onnx": _set("model.onnx", "evil.onnx"),
    "observation horizon": _set("observation.horizon", lambda v: v + 1),
    "executed horizon": _set("action.exec_horizon", lambda v: v + 1),
    "a servo law's gain": _set("controller", {"type": "servo", "k_p": 15.0, "delta_m": 0.001, "max_speed_m_s": 0.5}),
    "speed limit": _set("action.high", lambda v: [10 * x for x in v]),
    "close threshold": _set("action.close_threshold", 0.0),
    "de-standardisation": _set("model.standardisation.action_std", lambda v: [10 * x for x in v]),
}


@pytest.mark.parametrize("edit", sorted(MANIFEST_EDITS))
def test_an_edited_manifest_is_refused(edit, bundle, tmp_path):
    """The manifest is one of the files SHA256SUMS covers; rewriting SHA256SUMS too is caught by
    a pinned digest of it."""
    copy = _copy(bundle, tmp_path)
    (copy / "evil.onnx").write_bytes((copy / "policy.onnx").read_bytes())
    _edit_manifest(copy, MANIFEST_EDITS[edit])
    with pytest.raises(bundle_runner.BundleError, match=r"manifest\.json: sha256 \w+ does not match SHA256SUMS"):
        bundle_runner.PolicyRunner(copy)
    _reseal(copy)
    pinned = bundle_runner.bundle_digest(bundle[0])
    with pytest.raises(bundle_runner.BundleError, match=f"SHA256SUMS: sha256 \\w+ is not the expected {pinned}"):
        bundle_runner.PolicyRunner(copy, expected_sha256=pinned)


def test_a_bundle_without_sha256sums_is_refused_as_an_older_format(bundle, tmp_path):
    copy = _copy(bundle, tmp_path)
    (copy / "SHA256SUMS").unlink(missing_ok=True)
    with pytest.raises(bundle_runner.BundleError, match="SHA256SUMS: missing; .*format 2 and earlier"):
        bundle_runner.verify_bundle(copy)


NAMED = {"model.onnx": "policy.onnx", "model.torchscript": "policy.ts", "parity.file": "parity.npz"}


@pytest.mark.parametrize("key", sorted(NAMED))
def test_a_file_the_manifest_names_must_be_listed_in_sha256sums(key, bundle, tmp_path):
    from reap.bundle.verify import TorchScriptRunner, torchscript_parity

    copy = _copy(bundle, tmp_path)
    (copy / "evil.bin").write_bytes((copy / NAMED[key]).read_bytes())
    _edit_manifest(copy, _set(key, "evil.bin"), reseal=True)
    with pytest.raises(bundle_runner.BundleError, match=f"{key} names 'evil.bin', which SHA256SUMS does not list"):
        torchscript_parity(copy)  # the TorchScript runner on the parity record
    _reseal(copy, also=["evil.bin"])  # listed in SHA256SUMS, but not in the manifest's own files
    with pytest.raises(bundle_runner.BundleError, match=r"its files do not match SHA256SUMS \(evil\.bin\)"):
        TorchScriptRunner(copy)
    with pytest.raises(bundle_runner.BundleError, match="'evil.ts' is not listed in SHA256SUMS"):
        bundle_runner.Bundle(bundle[0]).read("evil.ts")


@pytest.mark.parametrize("name", ["../other/policy.onnx", "ABSOLUTE", "other/policy.onnx", "symlink"])
def test_a_path_out_of_the_bundle_is_refused(name, bundle, tmp_path):
    """A name the manifest gives, or SHA256SUMS lists, is a bare file name of the bundle's own
    folder, and no file of it is a symbolic link, whatever its hash."""
    copy = _copy(bundle, tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / "policy.onnx").write_bytes((copy / "policy.onnx").read_bytes())
    if name == "symlink":
        (copy / "policy.onnx").unlink()
        (copy / "policy.onnx").symlink_to(other / "policy.onnx")  # the same bytes, the same sha256
        with pytest.raises(bundle_runner.BundleError, match=r"policy\.onnx: a symbolic link"):
            bundle_runner.PolicyRunner(copy)
        return
    name = str(other / "policy.onnx") if name == "ABSOLUTE" else name
    if name == "other/policy.onnx":  # a folder inside the bundle: still not a bare name
        (copy / "other").mkdir()
        (copy / name).write_bytes((copy / "policy.onnx").read_bytes())
    _edit_manifest(copy, _set("model.onnx", name), reseal=True)
    with pytest.raises(bundle_runner.BundleError, match=f"'model.onnx' must be a file name inside the bundle.*{name}"):
        bundle_runner.PolicyRunner(copy)
    _reseal(copy, also=[name])  # SHA256SUMS naming it too
    with pytest.raises(bundle_runner.BundleError, match=f"SHA256SUMS, line \\d+: '{name}' is not a file of the bundle"):
        bundle_runner.PolicyRunner(copy)


MALFORMED = {
    "action.exec_horizon": lambda m: m["action"].pop("exec_horizon"),
    "observation.horizon": _set("observation.horizon", "two"),
    "action.low": _set("action.low", "-0.05"),
    "model": lambda m: m.pop("model"),
    "control_hz": _set("control_hz", float("nan")),
    "files": lambda m: m.pop("files"),
}


@pytest.mark.parametrize("key", sorted(MALFORMED))
def test_a_malformed_manifest_is_refused_naming_the_key_with_its_own_exit_code(key, bundle, tmp_path, capsys):
    copy = _copy(bundle, tmp_path)
    _edit_manifest(copy, MALFORMED[key], reseal=True)
    with pytest.raises(bundle_runner.BundleError, match=f"manifest.json: key '{key}'"):
        bundle_runner.PolicyRunner(copy)
    assert bundle_runner.main([str(copy)]) == bundle_runner.EXIT_REFUSED == 3
    assert f"key '{key}'" in capsys.readouterr().err


def test_a_parity_failure_exits_with_another_code_than_a_refusal(bundle, tmp_path, capsys):
    copy = _copy(bundle, tmp_path)
    _edit_manifest(copy, _set("parity.tolerance", -1.0), reseal=True)
    assert bundle_runner.main([str(copy)]) == bundle_runner.EXIT_PARITY == 1
    assert bundle_runner.main([str(copy), "--sha256", "0" * 64]) == bundle_runner.EXIT_REFUSED
    assert "is not the expected" in capsys.readouterr().err


class _RecordingRobot:
    def __init__(self, observation):
        self.observation, self.sent, self.stopped, self.done = observation, [], False, False

    def observe(self):
        return self.observation

    def send(self, command):
        self.sent.append(np.asarray(command))

    def stop(self):
        self.stopped = True


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_command_never_leaves_the_runner_and_the_robot_is_stopped(bad, bundle):
    runner = bundle_runner.PolicyRunner(bundle[0])
    with np.load(bundle[0] / "parity.npz") as data:
        observation = {k: data[k][0] for k in runner.manifest["parity"]["keys"]}
    planned = runner.network

    def network(inputs):
        out = planned(inputs).copy()
        out[..., 1] = bad
        return out

    runner.network = network
    robot = _RecordingRobot(observation)
    with pytest.raises(RuntimeError, match="non-finite v_y") as refused:
        bundle_runner.drive(runner, robot, max_steps=3)
    assert robot.sent == [] and robot.stopped and isinstance(refused.value, bundle_runner.CommandError)
    runner.network = lambda inputs: np.full_like(planned(inputs), 10.0)  # finite, beyond every limit
    runner.reset()
    np.testing.assert_array_equal(runner.step(observation), np.asarray(runner.manifest["action"]["high"], np.float32))
    runner.network = lambda inputs: planned(inputs)[..., :3]
    runner.reset()
    with pytest.raises(bundle_runner.CommandError, match=r"shape \(3,\)"):
        runner.step(observation)


def test_an_export_over_an_existing_bundle_leaves_a_valid_one_even_if_interrupted(bundle, tmp_path, monkeypatch):
    """Interrupted as the new bundle goes into place, the old one is still there, whole; a
    finished export leaves the new one; neither leaves a half-written folder beside it."""
    import shutil

    from reap.bundle import export as bundle_export

    out, _, model, eval_json = bundle
    target = tmp_path / "bundles" / "seed0"
    shutil.copytree(out, target)
    old = (target / "manifest.json").read_bytes()
    replace = os.replace

    def interrupted(src, dst):
        if os.fspath(dst) == os.fspath(target) and not os.fspath(src).endswith(".old"):
            raise KeyboardInterrupt  # the new bundle about to go into place
        replace(src, dst)

    monkeypatch.setattr(bundle_export, "_exchange", lambda a, b: False, raising=False)  # rename aside, then in
    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_bundle(model, eval_json, target, "ch5/ConvVQDense/seed0", parity_episodes=1, parity_seconds=1.0)
    monkeypatch.undo()
    bundle_runner.verify_bundle(target)
    assert (target / "manifest.json").read_bytes() == old
    assert [p.name for p in target.parent.iterdir()] == ["seed0"]
    manifest = export_bundle(model, eval_json, target, "ch5/ConvVQDense/seed0", parity_episodes=1, parity_seconds=1.0)
    assert bundle_runner.verify_bundle(target) == manifest and (target / "manifest.json").read_bytes() != old
    assert bundle_runner.replay_parity(target)["observations"] == 3  # the new record: one 1 s trial at 3 Hz
    assert [p.name for p in target.parent.iterdir()] == ["seed0"]


def _run_isolated(out):
    """The bundle's runner.py in a fresh interpreter without reap on the path: its report, and
    the torch or reap modules it imported."""
    script = f"""
import runpy, sys
runpy.run_path({str(out / "xarm_driver.py")!r})
sys.argv = ["runner.py", {str(out)!r}]
code = 0
try:
    runpy.run_path({str(out / "runner.py")!r}, run_name="__main__")
except SystemExit as stop:
    code = stop.code or 0
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "reap"))
print("IMPORTED", bad)
sys.exit(code or (1 if bad else 0))
"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [sys.executable, "-I", "-c", script], capture_output=True, text=True, env=env, cwd=out, timeout=120
    )


def test_the_bundled_runner_needs_neither_torch_nor_reap(bundle):
    result = _run_isolated(bundle[0])
    assert result.returncode == 0, result.stdout + result.stderr
    assert "IMPORTED []" in result.stdout and '"max_abs_error"' in result.stdout


def test_verification_drives_the_bundle_on_the_policys_own_trials(bundle, tmp_path):
    out, _, model, eval_json = bundle
    report = verify(out, model, eval_json, tmp_path / "verification.json")
    assert json.loads((tmp_path / "verification.json").read_text()) == report
    assert report["parity"]["ok"] and report["parity"]["torchscript_max_abs_error"] <= 1e-4
    loop = report["closed_loop"]
    assert loop["trials"] == 2 and loop["eager_successes"] == json.loads(eval_json.read_text())["successes"]
    assert loop["bundle_successes"] == loop["eager_successes"] and loop["trials_that_differ"] == []
    assert all(v > 0 for v in report["latency_ms_batch1_one_thread"].values())


def test_a_sampled_decoding_is_refused(tmp_path):
    over = {"encoder": {"channels": [4, 2]}, "head": {"n_bins": 4, "sample": True}}
    model = _checkpoint(tmp_path / "bet.pt", "ConvBeT", over)
    (tmp_path / "eval.json").write_text(json.dumps({"eval_seed": 1, "max_seconds": 2.0, "successes": [0]}))
    with pytest.raises(BundleExportError, match="samples its bins"):
        export_bundle(model, tmp_path / "eval.json", tmp_path / "b", "ch5/ConvBeT/seed0")
    assert not (tmp_path / "b").exists()


SAMPLING_HEADS = {
    "ConvBeT": {"encoder": {"channels": [4, 2]}, "head": {"n_bins": 4}},
    "ConvVQDP": {"encoder": {"channels": [4, 2]}, "head": {"down_dims": [16, 32], "obs_feature_dim": 16}},
    # the clean-chunk target: the runner turns the exported network's x0 into the DDIM step
    "ConvDP": {"encoder": {"channels": [4, 2]},
               "head": {"down_dims": [16, 32], "obs_feature_dim": 16, "prediction_type": "sample"}},
}  # fmt: skip


@pytest.mark.parametrize("variant", sorted(SAMPLING_HEADS))
def test_bet_and_diffusion_bundles_reproduce_their_plans(variant, tmp_path):
    """BeT: argmax over the bins inside the graph, any history up to its window (it is causal
    and reads an episode's first steps unpadded).  DP: the runner's own DDIM loop over the
    exported denoiser, from the noise each eager plan started from, gives the same chunk."""
    model = _checkpoint(tmp_path / "model.pt", variant, SAMPLING_HEADS[variant])
    eval_json = tmp_path / "eval.json"
    evaluate_ch5(
        variant, str(model), 2, 77, str(eval_json), str(tmp_path / "trace.npz"), str(tmp_path / "emb.npz"), 0,
        max_seconds=3.0, num_inference_steps=4, latency_repeats=2, track=False,
    )  # fmt: skip
    out = tmp_path / "bundle"
    manifest = export_bundle(model, eval_json, out, f"ch5/{variant}/seed0", parity_episodes=2, parity_seconds=3.0)
    report = verify(out, model, eval_json, tmp_path / "verification.json")
    assert report["parity"]["ok"], report["parity"]
    loop = report["closed_loop"]
    assert loop["eager_successes"] == json.loads(eval_json.read_text())["successes"]
    if variant == "ConvBeT":
        assert not manifest["observation"]["history_padding"] and "sampler" not in manifest["model"]
        assert loop["bundle_successes"] == loop["eager_successes"]
        return
    sampler = manifest["model"]["sampler"]
    assert sampler["timesteps"] == [75, 50, 25, 0] and sampler["alpha_prod_prev"][-1] == 1.0
    assert sampler["prediction"] == SAMPLING_HEADS[variant]["head"].get("prediction_type", "epsilon")
    assert sampler["clip_sample_range"] == pytest.approx(np.abs(FIT_ACTIONS).max())
    assert {"denoiser.onnx", "denoiser.ts"} <= set(manifest["files"])
    with np.load(out / "parity.npz") as data:
        assert data["noise"].shape == (18, 1, 16, 5)  # two 3 s trials at 3 Hz
    result = _run_isolated(out)  # the DDIM loop too needs neither torch nor reap
    assert result.returncode == 0 and "IMPORTED []" in result.stdout, result.stdout + result.stderr
    runner = bundle_runner.PolicyRunner(out)
    frames = np.zeros((2, 56, 84, 3), np.uint8)
    proprio = np.zeros((2, 4), np.float32)
    noise = np.random.default_rng(0).standard_normal((1, 16, 5)).astype(np.float32)
    np.testing.assert_array_equal(runner.plan(frames, proprio, noise), runner.plan(frames, proprio, noise))
    assert np.abs(runner.plan(frames, proprio, noise) - runner.plan(frames, proprio, -noise)).max() > 1e-3


def test_a_chapter_6_model_bundles_with_its_servo_law_and_drives_the_gantry_as_its_evaluation_did(tmp_path):
    """The grasp point out of the graph, Eq. 6.4 in the runner, the simulated gantry replaying
    the expert's grasp once servoing ends: the same steps and outcome as chapter 6's own loop."""
    from reap.bundle.adapters import adapter_for
    from reap.ch6.data import save_expert_demo
    from reap.ch6.env import GantryPickEnv
    from reap.ch6.evaluate import evaluate_ch6
    from reap.ch6.expert import record_expert_demo
    from reap.ch6.models import build_model, save_checkpoint, variant_spec

    env = GantryPickEnv()
    try:
        save_expert_demo(tmp_path / "demo.hdf5", record_expert_demo(4, n_mushrooms=3, env=env))
    finally:
        env.close()
    model = build_model(variant_spec("vq-rec", {"decoder": {"hidden": [16]}, "vq": {"codebook_size": 16}}))
    save_checkpoint(tmp_path / "model.pt", model, meta={"provenance": {"git_commit": "c6"}})
    eval_json = tmp_path / "eval.json"
    evaluate_ch6(
        "vq-rec", tmp_path / "model.pt", tmp_path / "demo.hdf5", 2, 11, 0, eval_json, tmp_path / "trace.npz",
        tmp_path / "offline.npz", tmp_path / "embeddings.npz", max_servo_seconds=1.0, latency_repeats=2, track=False,
    )  # fmt: skip
    out = tmp_path / "bundle"
    manifest = export_bundle(tmp_path / "model.pt", eval_json, out, "ch6/vq-rec/seed0", parity_seconds=1.0)
    assert manifest["controller"]["type"] == "servo" and manifest["controller"]["delta_m"] == 0.001
    assert manifest["observation"]["readings"] == ["rgb", "z"] and manifest["control_hz"] == 15.0
    assert manifest["action"]["names"] == ["v_x", "v_y", "v_z", "servo_done"]
    assert bundle_runner.replay_parity(out)["observations"] == 16  # 15 steps at 15 Hz, and the last plan
    report = verify(out, tmp_path / "model.pt", eval_json, tmp_path / "verification.json")
    assert report["parity"]["ok"] and report["closed_loop"]["trials_that_differ"] == []
    record = json.loads(eval_json.read_text())
    runner = bundle_runner.PolicyRunner(out)
    for trial, robot in zip(record["trial_results"], adapter_for("ch6").robots(record, 2), strict=True):
        bundle_runner.drive(runner, robot)
        assert (robot.steps, robot.servo_done, robot.success) == (
            trial["servo_steps"],
            trial["stopped"],
            trial["success"],
        )


def test_the_servo_law_stops_within_delta_and_keeps_the_direction_when_it_saturates():
    law = {"k_p": 1.5, "delta_m": 0.001, "max_speed_m_s": 0.06}
    np.testing.assert_array_equal(bundle_runner.servo_command([0.0005, 0.0, -0.0005], law), [0, 0, 0, 1])
    np.testing.assert_allclose(bundle_runner.servo_command([0.01, 0.0, -0.02], law), [0.015, 0, -0.03, 0], atol=1e-7)
    fast = bundle_runner.servo_command([0.2, 0.1, 0.0], law)
    np.testing.assert_allclose(fast, [0.06, 0.03, 0.0, 0.0], atol=1e-7)  # scaled as a whole


def test_a_chapter_4_agent_bundles_and_drives_the_panda_hand_as_its_evaluation_did(tmp_path):
    """Gray image in, 8-D command out, no proprioception: the runner on the shared episodes
    matches the eager controller of chapter 4's own evaluation loop, episode by episode."""
    import torch

    from reap.ch4.evaluate import policy_controller
    from reap.ch4.models.vae_bc import VAEBC, ModelConfig, Policy, save_checkpoint
    from reap.ch4.rollout import make_env, run_episode
    from reap.core.rollout import shared_episode_rngs

    torch.manual_seed(0)
    model = VAEBC(ModelConfig(channels=(4, 4, 8, 8), latent_dim=8, hidden=(16,)))
    mean, std = np.zeros(8, np.float32), np.full(8, 0.05, np.float32)
    save_checkpoint(tmp_path / "model.pt", model, "gray", mean, std, meta={"provenance": {"git_commit": "c4"}})
    env = make_env("partial", 15)
    controller = policy_controller(Policy(model, "gray", mean, std))
    eager = [
        int(run_episode(env, controller, rng, record_images=False)["success"]) for rng in shared_episode_rngs(9, 2)
    ]
    env.close()
    record = {"variant": "random_expert-partial-gray", "seed": 0, "randomisation": "partial", "episode_seed": 9,
              "max_steps": 15, "successes": eager}  # fmt: skip
    (tmp_path / "eval.json").write_text(json.dumps(record))
    out = tmp_path / "bundle"
    manifest = export_bundle(tmp_path / "model.pt", tmp_path / "eval.json", out, "ch4/random_expert-partial-gray/seed0",
                             parity_episodes=1, parity_seconds=0.5)  # fmt: skip
    image = manifest["observation"]["image"]
    assert (image["key"], image["shape"], manifest["observation"]["readings"]) == ("gray", [61, 89, 1], ["gray"])
    assert "proprio" not in manifest["model"]["inputs"] and manifest["control_hz"] == 20.0
    assert bundle_runner.replay_parity(out)["observations"] == 10  # 0.5 s at 20 Hz
    report = verify(out, tmp_path / "model.pt", tmp_path / "eval.json", tmp_path / "verification.json")
    assert report["parity"]["ok"]
    assert report["closed_loop"]["bundle_successes"] == eager and report["closed_loop"]["trials_that_differ"] == []
