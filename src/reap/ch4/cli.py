"""`reap ch4-*`: chapter 4 (behavioural cloning in the PyBullet MushroomPick task)."""

from __future__ import annotations

import json

from reap.core.cli import add_tune_arguments, run_tune


def _ch4_generate(args) -> None:
    from reap.ch4.data import generate_shard

    generate_shard(args.kind, args.randomisation, args.episodes, args.seed, args.max_steps, args.out)


def _ch4_train(args) -> None:
    from reap.ch4.train import train_variant
    from reap.core.tune.space import apply_params
    from reap.core.tune.stage import load_tuned

    spec = apply_params(json.loads(args.spec), load_tuned(args.tuned))
    train_variant(args.variant, spec, args.random_data or [], args.expert_data, args.seed, args.out_dir)


def _ch4_tune(args) -> None:
    from reap.ch4.tune import tune_variant

    run_tune(args, tune_variant, "ch4-tune", random_paths=args.random_data or [], expert_paths=args.expert_data)


def _ch4_evaluate(args) -> None:
    from reap.ch4.evaluate import evaluate_policy

    evaluate_policy(
        variant=args.variant,
        model_path=args.model,
        randomisation=args.randomisation,
        episodes=args.episodes,
        episode_seed=args.episode_seed,
        max_steps=args.max_steps,
        out=args.out,
        trace=args.trace,
        seed=args.seed,
    )


def _ch4_expert_trace(args) -> None:
    from reap.ch4.evaluate import expert_trace

    expert_trace(
        randomisation=args.randomisation, episode_seed=args.episode_seed, max_steps=args.max_steps, out=args.out
    )


def _ch4_table(args) -> None:
    from reap.ch4.analysis import make_table

    make_table(args.evals, args.out_csv, args.out_md)


def _ch4_figure(args) -> None:
    from reap.ch4.analysis import make_trajectory_figure

    make_trajectory_figure(args.agent, args.expert, args.out_png, args.out_pdf)


def register(sub) -> None:
    """Add the chapter-4 subcommands to the `reap` parser."""
    p = sub.add_parser("ch4-generate", help="scripted-expert or OU random trajectories, one HDF5 shard")
    p.add_argument("--kind", choices=["expert", "random"], required=True)
    p.add_argument("--randomisation", choices=["partial", "full"], required=True)
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--max-steps", type=int, required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_ch4_generate)

    p = sub.add_parser("ch4-train", help="three-stage VAE + BC training of one variant and seed")
    p.add_argument("--variant", required=True)
    p.add_argument("--spec", required=True, help="the variant's resolved spec, as JSON")
    p.add_argument("--random-data", nargs="*", default=[])
    p.add_argument("--expert-data", nargs="+", required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out-dir", required=True)
    p.add_argument("--tuned", default=None, help="tuned.yaml whose best parameters override the spec")
    p.set_defaults(func=_ch4_train)

    p = sub.add_parser("ch4-tune", help="Optuna study of one variant; writes tuned.yaml")
    add_tune_arguments(
        p,
        spec_help="the variant's resolved spec, as JSON",
        space_help="search space, as JSON",
        tune_help="tune settings (n_trials, seed, pruner, objective, storage, batch), JSON",
    )
    p.add_argument("--random-data", nargs="*", default=[])
    p.add_argument("--expert-data", nargs="+", required=True)
    p.set_defaults(func=_ch4_tune)

    p = sub.add_parser("ch4-evaluate", help="success rate on the shared evaluation episodes")
    p.add_argument("--variant", required=True)
    p.add_argument("--model", required=True)
    p.add_argument("--randomisation", choices=["partial", "full"], required=True)
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--episode-seed", type=int, required=True)
    p.add_argument("--max-steps", type=int, required=True)
    p.add_argument("--seed", type=int, required=True, help="training seed of the model")
    p.add_argument("--out", required=True)
    p.add_argument("--trace", required=True)
    p.set_defaults(func=_ch4_evaluate)

    p = sub.add_parser("ch4-expert-trace", help="the expert on the first evaluation episode (Fig 4.5)")
    p.add_argument("--randomisation", choices=["partial", "full"], required=True)
    p.add_argument("--episode-seed", type=int, required=True)
    p.add_argument("--max-steps", type=int, required=True)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_ch4_expert_trace)

    p = sub.add_parser("ch4-table", help="Table 4.2 from eval.json files")
    p.add_argument("--evals", nargs="+", required=True)
    p.add_argument("--out-csv", required=True)
    p.add_argument("--out-md", required=True)
    p.set_defaults(func=_ch4_table)

    p = sub.add_parser("ch4-figure", help="Fig 4.5: expert vs agent over time")
    p.add_argument("--agent", required=True)
    p.add_argument("--expert", required=True)
    p.add_argument("--out-png", required=True)
    p.add_argument("--out-pdf", required=True)
    p.set_defaults(func=_ch4_figure)
