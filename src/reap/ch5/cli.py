"""`reap ch5-*`: chapter 5 (the eight architectures of Table 5.1 on the simulated xArm6 mock-ups).

Every subcommand ends with one summary line on stderr, so a Snakemake log shows at a
glance what a job did.
"""

from __future__ import annotations

import json
import time

from reap.core.cli import add_tune_arguments, run_tune, say


def _ch5_generate(args) -> None:
    from reap.ch5.data import generate_ch5_shard

    t0 = time.perf_counter()
    s = generate_ch5_shard(
        args.mockups, args.episodes, args.seed, args.out, offsets_per_demo=args.offsets_per_demo or None
    )
    say(
        f"ch5-generate: {s['successes']}/{s['episodes']} demonstrations (mock-ups {s['mockups']}, "
        f"seed {s['seed']}) -> {s['trajectories']} trajectories, {s['samples']} steps in "
        f"{time.perf_counter() - t0:.1f} s -> {args.out}"
    )


def _spec(args) -> dict:
    from reap.ch5.tune import apply_ch5_params
    from reap.core.tune.stage import load_tuned

    return apply_ch5_params(json.loads(args.spec), load_tuned(args.tuned))


def _ch5_train(args) -> None:
    from reap.ch5.train import train_ch5_variant

    m = train_ch5_variant(args.variant, _spec(args), args.data, args.seed, args.out_dir)
    say(
        f"ch5-train {args.variant} seed {args.seed}: val_loss {m['val_loss']:.5g}, val_action_mse "
        f"{m['val_action_mse']:.5g} after {len(m['epochs'])} epoch(s), {m['data']['n_train_windows']} windows, "
        f"{m['parameters']['total']:,} parameters, {m['timing']['total_seconds']:.1f} s -> {m['model_path']}"
    )


def _ch5_tune(args) -> None:
    from reap.ch5.tune import tune_ch5_variant

    run_tune(args, tune_ch5_variant, "ch5-tune", data_paths=args.data)


def _ch5_evaluate(args) -> None:
    from reap.ch5.evaluate import evaluate_ch5

    r = evaluate_ch5(
        args.variant,
        args.model,
        args.trials,
        args.eval_seed,
        args.out,
        args.trace,
        args.embeddings,
        args.seed,
        max_seconds=args.max_seconds,
        num_inference_steps=args.num_inference_steps,
        embedding_trials=args.embedding_trials,
        threads=args.threads,
    )
    per = ", ".join(f"{k}: {v['successes']}/{v['trials']}" for k, v in r["per_mockup"].items())
    say(
        f"ch5-evaluate {args.variant} seed {args.seed}: success {r['success_rate']:.2f} over {r['trials']} trials "
        f"(per mock-up {per}), batch-1 inference {r['inference_ms_batch1']:.1f} ms, "
        f"{r['wall_seconds']:.1f} s -> {args.out}"
    )


def _ch5_expert_trace(args) -> None:
    from reap.ch5.evaluate import evaluate_expert, expert_trace

    if args.out_eval:
        r = evaluate_expert(args.trials, args.eval_seed, args.out_eval, args.out, max_seconds=args.max_seconds)
        per = ", ".join(f"{k}: {v['successes']}/{v['trials']}" for k, v in r["per_mockup"].items())
        say(
            f"ch5-expert-trace: expert success {r['success_rate']:.2f} over {r['trials']} trials (per mock-up "
            f"{per}) -> {args.out_eval}, trial 0 -> {args.out}"
        )
        return
    r = expert_trace(args.eval_seed, args.out, trial=args.trial, max_seconds=args.max_seconds)
    say(
        f"ch5-expert-trace: trial {args.trial} (mock-up {r['mockup_id']}) "
        f"{'succeeded' if r['success'] else 'FAILED'} in {r['seconds']:.1f} s -> {args.out}"
    )


def _ch5_table(args) -> None:
    from reap.ch5.analysis import make_table

    rows = make_table(args.evals, args.out_csv, args.out_md)
    best = max(rows, key=lambda r: -1 if r["success_mean"] != r["success_mean"] else r["success_mean"])
    say(
        f"ch5-table: {len(rows)} variants from {len(args.evals)} eval files; best {best['variant']} "
        f"{best['success_mean']:.2f} -> {args.out_md}"
    )


def _ch5_figures(args) -> None:
    from reap.ch5.analysis import make_figures

    paths = make_figures(
        args.evals, args.agent_trace, args.expert_trace, args.embeddings_vq, args.embeddings_plain, args.out_dir
    )
    say(f"ch5-figures: wrote {len(paths)} files -> {args.out_dir}")


def _ch5_scaling_figure(args) -> None:
    from reap.ch5.scaling import make_scaling_figure

    rows = make_scaling_figure(args.evals, args.out_png, args.out_pdf, args.out_csv)
    say(f"ch5-scaling-figure: {len(rows)} points from {len(args.evals)} eval files -> {args.out_png}")


def _ch5_probe_diffusion(args) -> None:
    from reap.ch5.probe import run_probe

    r = run_probe(
        args.config,
        args.out,
        demos=args.demos,
        steps=args.steps,
        recipes=args.recipes,
        trials=args.trials,
        down_dims=args.down_dims,
        obs_feature_dim=args.obs_feature_dim,
        seed=args.seed,
        batch_size=args.batch_size,
        lr=args.lr,
        inference_steps=args.num_inference_steps,
        max_seconds=args.max_seconds,
        threads=args.threads,
    )
    rows = "; ".join(
        f"{row['recipe']}@{row['steps']}: {row['heldout_error']:.3f}, {row['successes']}/{row['trials']}"
        for row in r["rows"]
    )
    say(
        f"ch5-probe-diffusion: {r['data']['n_demonstrations']} demonstrations, held-out error and closed loop "
        f"{rows} in {r['timing']['wall_seconds']:.0f} s -> {args.out}"
    )


def register(sub) -> None:
    """Add the chapter-5 subcommands to the `reap` parser."""
    p = sub.add_parser("ch5-generate", help="expert demonstrations on the xArm6 mock-ups, one HDF5 shard")
    p.add_argument("--mockups", type=int, nargs="+", required=True, help="mock-up ids (1-4; 5 is held out)")
    p.add_argument("--episodes", type=int, required=True, help="recorded demonstrations in this shard")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument(
        "--offsets-per-demo",
        type=int,
        default=0,
        help="sub-sampled 3 Hz trajectories kept per demonstration (0: all 10-13)",
    )
    p.set_defaults(func=_ch5_generate)

    p = sub.add_parser("ch5-train", help="end-to-end training of one Table 5.1 variant and seed")
    p.add_argument("--variant", required=True)
    p.add_argument("--spec", required=True, help='{"model": {...overrides}, "train": {...}}, as JSON')
    p.add_argument("--data", nargs="+", required=True, help="chapter-5 demonstration shards")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out-dir", required=True)
    p.add_argument("--tuned", default=None, help="tuned.yaml whose best parameters override the spec")
    p.set_defaults(func=_ch5_train)

    p = sub.add_parser("ch5-tune", help="Optuna study of one variant; writes tuned.yaml")
    add_tune_arguments(
        p,
        spec_help="the variant's spec, as JSON",
        space_help="search space, as JSON (keys like head.n_bins, train.lr)",
        tune_help="n_trials, seed, pruner, objective (val_action_mse | val_loss | rollout), storage, JSON",
    )
    p.add_argument("--data", nargs="+", required=True)
    p.set_defaults(func=_ch5_tune)

    p = sub.add_parser("ch5-evaluate", help="success on the shared trials (10 per mock-up), latency, trace")
    p.add_argument("--variant", required=True)
    p.add_argument("--model", required=True)
    p.add_argument("--trials", type=int, required=True, help="thesis: 50 (10 per mock-up)")
    p.add_argument("--eval-seed", type=int, required=True, help="the same for every variant and seed")
    p.add_argument("--seed", type=int, required=True, help="training seed of the model")
    p.add_argument("--out", required=True, help="eval.json")
    p.add_argument("--trace", required=True, help="trace.npz of trial 0 (Fig 5.7)")
    p.add_argument("--embeddings", required=True, help="embeddings.npz of the first trial(s) (Fig 5.9)")
    p.add_argument("--max-seconds", type=float, default=30.0)
    p.add_argument(
        "--num-inference-steps",
        type=int,
        default=None,
        help="denoising steps per Diffusion Policy plan (default: as trained)",
    )
    p.add_argument("--embedding-trials", type=int, default=1)
    p.add_argument("--threads", type=int, default=1, help="torch threads (latency is reported for this)")
    p.set_defaults(func=_ch5_evaluate)

    p = sub.add_parser("ch5-expert-trace", help="the expert on an evaluation trial (Fig 5.7), or on all of them")
    p.add_argument("--eval-seed", type=int, required=True)
    p.add_argument("--trial", type=int, default=0)
    p.add_argument("--trials", type=int, default=50, help="with --out-eval: trials the expert is scored on")
    p.add_argument(
        "--out-eval",
        default=None,
        help="eval.json of the expert on trials 0..N-1 (Table 5.1's expert row); --out gets trial 0",
    )
    p.add_argument("--max-seconds", type=float, default=30.0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_ch5_expert_trace)

    p = sub.add_parser("ch5-table", help="Table 5.1 from eval.json files")
    p.add_argument("--evals", nargs="+", required=True)
    p.add_argument("--out-csv", required=True)
    p.add_argument("--out-md", required=True)
    p.set_defaults(func=_ch5_table)

    p = sub.add_parser("ch5-figures", help="Figs 5.7, 5.8, 5.9 as fig_5_{7,8,9}.{png,pdf}")
    p.add_argument("--evals", nargs="+", required=True, help="every eval.json (Fig 5.8)")
    p.add_argument("--agent-trace", required=True, help="trace.npz of the Fig 5.7 agent")
    p.add_argument("--expert-trace", required=True)
    p.add_argument("--embeddings-vq", required=True, help="embeddings.npz of ConvVQDense (Fig 5.9, top)")
    p.add_argument("--embeddings-plain", required=True, help="embeddings.npz of ConvDense (Fig 5.9, bottom)")
    p.add_argument("--out-dir", required=True)
    p.set_defaults(func=_ch5_figures)

    p = sub.add_parser("ch5-scaling-figure", help="success vs number of demonstrations (fig_5_scaling)")
    p.add_argument("--evals", nargs="+", required=True, help="the scaling study's eval.json files")
    p.add_argument("--out-png", required=True)
    p.add_argument("--out-pdf", required=True)
    p.add_argument("--out-csv", required=True)
    p.set_defaults(func=_ch5_scaling_figure)

    p = sub.add_parser(
        "ch5-probe-diffusion",
        help="Diffusion Policy's recipe (target, steps) on a low-dimensional proxy of the picking task",
    )
    p.add_argument(
        "--config", default="config/config.yaml", help="profile whose ch5 demonstrations and trials are used"
    )
    p.add_argument("--demos", type=int, default=None, help="first N demonstrations (default: all the profile's)")
    p.add_argument("--steps", type=int, nargs="+", default=[200, 1000], help="optimiser-step checkpoints")
    p.add_argument(
        "--recipes",
        nargs="+",
        default=["dense", "dp-epsilon", "dp-sample", "dp-v_prediction"],
        choices=["dense", "dp-epsilon", "dp-sample", "dp-v_prediction"],
    )
    p.add_argument("--trials", type=int, default=20, help="closed-loop trials (Table 5.1's, from the start)")
    p.add_argument("--down-dims", type=int, nargs="+", default=[64, 128, 256], help="the U-Net's widths")
    p.add_argument("--obs-feature-dim", type=int, default=256)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--num-inference-steps", type=int, default=None, help="DDIM steps (default: ch5.eval's)")
    p.add_argument("--max-seconds", type=float, default=None, help="trial length (default: ch5.eval's)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="results/probes/diffusion_lowdim.json", help="JSON; the table goes beside it (.md)")
    p.set_defaults(func=_ch5_probe_diffusion)
