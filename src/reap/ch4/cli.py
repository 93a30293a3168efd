"""`reap ch4-*`: chapter 4 (behavioural cloning in the PyBullet MushroomPick task)."""

from __future__ import annotations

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
    tune_args,
    tuned_spec,
)


def _ch4_generate(args) -> None:
    from reap.ch4.data import generate_shard

    generate_shard(args.kind, args.randomisation, args.episodes, args.seed, args.max_steps, args.out)


def _ch4_train(args) -> None:
    from reap.ch4.train import train_variant
    from reap.core.tune.space import apply_params

    spec = tuned_spec(args, apply_params)
    train_variant(args.variant, spec, args.random_data or [], args.expert_data, args.seed, args.out_dir)


def _ch4_tune(args) -> None:
    from reap.ch4.tune import tune_variant

    run_tune(args, tune_variant, "ch4-tune", random_paths=args.random_data or [], expert_paths=args.expert_data)


def _ch4_evaluate(args) -> None:
    from reap.ch4.evaluate import evaluate_policy

    evaluate_policy(
        model_path=args.model,
        first_episode=args.first_scene,
        round_index=args.round,
        plan=round_plan_arg(args),
        **keywords(args, "variant", "randomisation", "episodes", "episode_seed", "max_steps", "out", "trace", "seed"),
    )


def _ch4_expert_trace(args) -> None:
    from reap.ch4.evaluate import expert_trace

    expert_trace(**keywords(args, "randomisation", "episode_seed", "max_steps", "out"))


def _ch4_table(args) -> None:
    from reap.ch4.analysis import make_table

    make_table(args.evals, args.out_csv, args.out_md)


def _ch4_figure(args) -> None:
    from reap.ch4.analysis import make_trajectory_figure

    make_trajectory_figure(args.agent, args.expert, args.out_png, args.out_pdf)


def _ch4_probe(args) -> None:
    from reap.ch4.probe import probe_variant

    probe_variant(args.model, args.metrics, args.random_data, args.expert_data, args.out)


def _ch4_pretraining_figure(args) -> None:
    from reap.ch4.pretraining_figure import make_pretraining_figure

    make_pretraining_figure(args.probes, args.evals, args.out_png, args.out_pdf)


RANDOMISATION = arg("--randomisation", choices=["partial", "full"])
EPISODE_SEED, MAX_STEPS = arg("--episode-seed", type=int), arg("--max-steps", type=int)
RANDOM_DATA, EXPERT_DATA = arg("--random-data", nargs="*", default=[]), arg("--expert-data", nargs="+")

COMMANDS = (
    command(
        "ch4-generate",
        "scripted-expert or OU random trajectories, one HDF5 shard",
        _ch4_generate,
        arg("--kind", choices=["expert", "random"]),
        RANDOMISATION,
        arg("--episodes", type=int),
        arg("--seed", type=int),
        MAX_STEPS,
        arg("--out"),
    ),
    command(
        "ch4-train",
        "three-stage VAE + BC training of one variant and seed",
        _ch4_train,
        arg("--variant"),
        arg("--spec", help="the variant's resolved spec, as JSON"),
        RANDOM_DATA,
        EXPERT_DATA,
        arg("--seed", type=int),
        arg("--out-dir"),
        TUNED,
    ),
    command(
        "ch4-tune",
        "Optuna study of one variant; writes tuned.yaml",
        _ch4_tune,
        tune_args(
            spec_help="the variant's resolved spec, as JSON",
            space_help="search space, as JSON",
            tune_help="tune settings (n_trials, seed, pruner, objective, storage, batch), JSON",
        ),
        RANDOM_DATA,
        EXPERT_DATA,
    ),
    command(
        "ch4-evaluate",
        "success rate on the shared evaluation episodes",
        _ch4_evaluate,
        arg("--variant"),
        arg("--model"),
        RANDOMISATION,
        arg("--episodes", type=int),
        EPISODE_SEED,
        MAX_STEPS,
        arg("--seed", type=int, help="training seed of the model"),
        ROUND_ARGS,
        arg("--out"),
        arg("--trace", default=None, help="episode 0's trace (Fig 4.5); only the round that holds it"),
    ),
    command(
        "ch4-expert-trace",
        "the expert on the first evaluation episode (Fig 4.5)",
        _ch4_expert_trace,
        RANDOMISATION,
        EPISODE_SEED,
        MAX_STEPS,
        arg("--out"),
    ),
    command("ch4-table", "Table 4.2 from eval.json files", _ch4_table, TABLE_FILES),
    command(
        "ch4-figure",
        "Fig 4.5: expert vs agent over time",
        _ch4_figure,
        arg("--agent"),
        arg("--expert"),
        FIGURE_FILES,
    ),
    command(
        "ch4-probe",
        "what the VAE's latent holds before and after the joint stage, its reconstruction, and "
        "whether the random trajectories cover the expert's states (probe.json)",
        _ch4_probe,
        arg("--model", help="the run's model.pt"),
        arg("--metrics", help="the run's train_metrics.json"),
        arg("--random-data", nargs="+", help="random-trajectory shards of the variant's randomisation (every variant)"),
        arg("--expert-data", nargs="+", help="the expert shards the run trained on, in the same order"),
        arg("--out"),
    ),
    command(
        "ch4-pretraining-figure",
        "whether random-trajectory pre-training helps, from probe.json and eval.json files",
        _ch4_pretraining_figure,
        arg("--probes", nargs="+"),
        arg("--evals", nargs="+"),
        FIGURE_FILES,
    ),
)
