"""`reap ch5-*`: chapter 5 (the eight architectures of Table 5.1 on the simulated xArm6 mock-ups).

Every subcommand ends with one summary line on stderr, so a Snakemake log shows at a
glance what a job did.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from reap.ch5.probe_recipes import BET_RECIPES, DIFFUSION_RECIPES, RECIPES
from reap.core.cli import (
    FIGURE_FILES,
    ROUND_ARGS,
    TABLE_FILES,
    TUNED,
    arg,
    command,
    keywords,
    round_plan_arg,
    run_tune,
    say,
    tune_args,
    tuned_spec,
)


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


def _ch5_train(args) -> None:
    from reap.ch5.train import train_ch5_variant
    from reap.ch5.tune import apply_ch5_params

    m = train_ch5_variant(args.variant, tuned_spec(args, apply_ch5_params), args.data, args.seed, args.out_dir)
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
        first_trial=args.first_scene,
        round_index=args.round,
        plan=round_plan_arg(args),
        **keywords(args, "max_seconds", "num_inference_steps", "embedding_trials", "threads"),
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


def _ch5_probe_heads(args) -> None:
    from reap.ch5.probe import run_probe

    r = run_probe(
        args.config,
        args.out,
        inference_steps=args.num_inference_steps,
        **keywords(
            args,
            "demos",
            "steps",
            "recipes",
            "trials",
            "down_dims",
            "obs_feature_dim",
            "seed",
            "batch_size",
            "lr",
            "max_seconds",
            "threads",
        ),  # fmt: skip
    )
    rows = "; ".join(
        f"{row['recipe']}@{row['steps']}: {row['heldout_error']:.3f}, {row['successes']}/{row['trials']}"
        for row in r["rows"]
    )
    say(
        f"{args.command}: {r['data']['n_demonstrations']} demonstrations, held-out error and closed loop "
        f"{rows} in {r['timing']['wall_seconds']:.0f} s -> {args.out}"
    )


def _probe_command(name: str, description: str, recipes: Sequence[str], steps: list[int], out: str):
    """``reap <name>``: the low-dimensional head probe (reap.ch5.probe) with its own recipes and output."""
    return command(
        name,
        description,
        _ch5_probe_heads,
        arg("--config", default="config/config.yaml", help="profile whose ch5 demonstrations and trials are used"),
        arg("--demos", type=int, default=None, help="first N demonstrations (default: all the profile's)"),
        arg("--steps", type=int, nargs="+", default=steps, help="optimiser-step checkpoints"),
        arg("--recipes", nargs="+", default=list(recipes), choices=list(RECIPES)),
        arg("--trials", type=int, default=20, help="closed-loop trials (Table 5.1's, from the start)"),
        arg("--down-dims", type=int, nargs="+", default=[64, 128, 256], help="the U-Net's widths (DP recipes)"),
        arg("--obs-feature-dim", type=int, default=256, help="DP recipes"),
        arg("--seed", type=int, default=0),
        arg("--batch-size", type=int, default=64),
        arg("--lr", type=float, default=1e-3),
        arg("--num-inference-steps", type=int, default=None, help="DDIM steps (default: ch5.eval's)"),
        arg("--max-seconds", type=float, default=None, help="trial length (default: ch5.eval's)"),
        arg("--threads", type=int, default=1),
        arg("--out", default=out, help="JSON; the table goes beside it (.md)"),
    )


COMMANDS = (
    command(
        "ch5-generate",
        "expert demonstrations on the xArm6 mock-ups, one HDF5 shard",
        _ch5_generate,
        arg("--mockups", type=int, nargs="+", help="mock-up ids (1-4; 5 is held out)"),
        arg("--episodes", type=int, help="recorded demonstrations in this shard"),
        arg("--seed", type=int),
        arg("--out"),
        arg(
            "--offsets-per-demo",
            type=int,
            default=0,
            help="sub-sampled 3 Hz trajectories kept per demonstration (0: all 10-13)",
        ),
    ),
    command(
        "ch5-train",
        "end-to-end training of one Table 5.1 variant and seed",
        _ch5_train,
        arg("--variant"),
        arg("--spec", help='{"model": {...overrides}, "train": {...}}, as JSON'),
        arg("--data", nargs="+", help="chapter-5 demonstration shards"),
        arg("--seed", type=int),
        arg("--out-dir"),
        TUNED,
    ),
    command(
        "ch5-tune",
        "Optuna study of one variant; writes tuned.yaml",
        _ch5_tune,
        tune_args(
            spec_help="the variant's spec, as JSON",
            space_help="search space, as JSON (keys like head.n_bins, train.lr)",
            tune_help="n_trials, seed, pruner, objective (val_action_mse | val_loss | rollout), storage, JSON",
        ),
        arg("--data", nargs="+"),
    ),
    command(
        "ch5-evaluate",
        "success on the shared trials (10 per mock-up), latency, trace",
        _ch5_evaluate,
        arg("--variant"),
        arg("--model"),
        arg("--trials", type=int, help="thesis: 50 (10 per mock-up)"),
        arg("--eval-seed", type=int, help="the same for every variant and seed"),
        arg("--seed", type=int, help="training seed of the model"),
        ROUND_ARGS,
        arg("--out", help="the round's record (eval.json of a single round)"),
        arg("--trace", default=None, help="trace.npz of trial 0 (Fig 5.7); only the round that holds it"),
        arg("--embeddings", default=None, help="embeddings.npz of the first trial(s) (Fig 5.9); round 0 only"),
        arg("--max-seconds", type=float, default=30.0),
        arg(
            "--num-inference-steps",
            type=int,
            default=None,
            help="denoising steps per Diffusion Policy plan (default: as trained)",
        ),
        arg("--embedding-trials", type=int, default=1),
        arg("--threads", type=int, default=1, help="torch threads (latency is reported for this)"),
    ),
    command(
        "ch5-expert-trace",
        "the expert on an evaluation trial (Fig 5.7), or on all of them",
        _ch5_expert_trace,
        arg("--eval-seed", type=int),
        arg("--trial", type=int, default=0),
        arg("--trials", type=int, default=50, help="with --out-eval: trials the expert is scored on"),
        arg(
            "--out-eval",
            default=None,
            help="eval.json of the expert on trials 0..N-1 (Table 5.1's expert row); --out gets trial 0",
        ),
        arg("--max-seconds", type=float, default=30.0),
        arg("--out"),
    ),
    command("ch5-table", "Table 5.1 from eval.json files", _ch5_table, TABLE_FILES),
    command(
        "ch5-figures",
        "Figs 5.7, 5.8, 5.9 as fig_5_{7,8,9}.{png,pdf}",
        _ch5_figures,
        arg("--evals", nargs="+", help="every eval.json (Fig 5.8)"),
        arg("--agent-trace", help="trace.npz of the Fig 5.7 agent"),
        arg("--expert-trace"),
        arg("--embeddings-vq", help="embeddings.npz of ConvVQDense (Fig 5.9, top)"),
        arg("--embeddings-plain", help="embeddings.npz of ConvDense (Fig 5.9, bottom)"),
        arg("--out-dir"),
    ),
    command(
        "ch5-scaling-figure",
        "success vs number of demonstrations (fig_5_scaling)",
        _ch5_scaling_figure,
        arg("--evals", nargs="+", help="the scaling study's eval.json files"),
        FIGURE_FILES,
        arg("--out-csv"),
    ),
    _probe_command(
        "ch5-probe-diffusion",
        "Diffusion Policy's recipe (target, steps) on a low-dimensional proxy of the picking task",
        DIFFUSION_RECIPES,
        [200, 1000],
        "results/probes/diffusion_lowdim.json",
    ),
    _probe_command(
        "ch5-probe-bet",
        "BeT's recipe (loss, bins, offsets, history, steps) on the same proxy, its bins and offsets scored apart",
        BET_RECIPES,
        [350, 1350, 3000],  # ConvBeT's optimiser steps at the default profile, Dense's, and beyond
        "results/probes/bet_lowdim.json",
    ),
)
