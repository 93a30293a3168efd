"""`reap bundle-export` and `reap bundle-verify`: the deployment stage's rules call these."""

from __future__ import annotations

from reap.core.cli import arg, command, say


def _export(args) -> None:
    from reap.bundle.export import export_bundle
    from reap.bundle.runner import bundle_digest

    manifest = export_bundle(
        args.model, args.eval, args.out_dir, args.policy_id,
        parity_episodes=args.parity_episodes, parity_seconds=args.parity_seconds,
    )  # fmt: skip
    say(
        f"bundle-export {manifest['policy_id']}: {len(manifest['files']) + 2} files -> {args.out_dir} "
        f"(SHA256SUMS sha256 {bundle_digest(args.out_dir)})"
    )


def _verify(args) -> None:
    from reap.bundle.verify import verify

    r = verify(args.bundle, args.model, args.eval, args.out, trials=args.trials)
    loop, lat = r["closed_loop"], r["latency_ms_batch1_one_thread"]
    say(
        f"bundle-verify {r['policy_id']}: parity {r['parity']['onnx_max_abs_error']:.2e} (onnx), "
        f"{r['parity']['torchscript_max_abs_error']:.2e} (torchscript); closed loop "
        f"{sum(loop['bundle_successes'])}/{loop['trials']} vs eager {sum(loop['eager_successes'])}/{loop['trials']}; "
        f"latency {lat['onnxruntime']:.2f} ms onnxruntime vs {lat['eager_pytorch']:.2f} ms eager -> {args.out}"
    )
    if not r["parity"]["ok"]:
        raise SystemExit(f"bundle-verify {r['policy_id']}: parity above tolerance {r['parity']['tolerance']:g}")


COMMANDS = (
    command(
        "bundle-export",
        "a trained policy as a deployment bundle (ONNX, TorchScript, manifest)",
        _export,
        arg("--model", help="the policy's model.pt"),
        arg("--eval", help="its eval.json (the success it reached, the trials)"),
        arg("--out-dir"),
        arg("--policy-id", help="<chapter>/<variant>/seed<k>"),
        arg("--parity-episodes", type=int, default=1, help="evaluation trials recorded for the parity check"),
        arg("--parity-seconds", type=float, default=10.0, help="seconds recorded of each"),
    ),
    command(
        "bundle-verify",
        "a bundle's parity, closed-loop success and latency",
        _verify,
        arg("--bundle"),
        arg("--model"),
        arg("--eval"),
        arg("--trials", type=int, default=None, help="closed-loop trials (default: all of the evaluation's)"),
        arg("--out"),
    ),
)
