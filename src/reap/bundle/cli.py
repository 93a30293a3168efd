"""`reap bundle-export` and `reap bundle-verify`: the deployment stage's rules call these."""

from __future__ import annotations

from reap.core.cli import say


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


def register(sub) -> None:
    p = sub.add_parser("bundle-export", help="a trained policy as a deployment bundle (ONNX, TorchScript, manifest)")
    p.add_argument("--model", required=True, help="the policy's model.pt")
    p.add_argument("--eval", required=True, help="its eval.json (the success it reached, the trials)")
    p.add_argument("--out-dir", required=True)
    p.add_argument("--policy-id", required=True, help="<chapter>/<variant>/seed<k>")
    p.add_argument("--parity-episodes", type=int, default=1, help="evaluation trials recorded for the parity check")
    p.add_argument("--parity-seconds", type=float, default=10.0, help="seconds recorded of each")
    p.set_defaults(func=_export)

    p = sub.add_parser("bundle-verify", help="a bundle's parity, closed-loop success and latency")
    p.add_argument("--bundle", required=True)
    p.add_argument("--model", required=True)
    p.add_argument("--eval", required=True)
    p.add_argument("--trials", type=int, default=None, help="closed-loop trials (default: all of the evaluation's)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_verify)
