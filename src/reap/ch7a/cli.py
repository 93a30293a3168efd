"""`reap ch7a-*`: chapter 7a (robomimic Lift, Can, Square in robosuite): data, training,
rollouts, Table 7.1 and the slot figures.

Every subcommand ends with one summary line on stderr, so a Snakemake log shows at a
glance what a job did.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from reap.core.cli import (
    ROUND_ARGS,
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
from reap.core.io import atomic_write


def _link_or_copy(src: Path, out: Path) -> None:
    """``out`` as a hard link to the cached ``src`` (no second copy), a copy across file systems."""

    def write(tmp: str) -> None:
        os.unlink(tmp)
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)

    atomic_write(out, write)


def _auto_source(args) -> tuple[str, str | None, str]:
    """``auto``'s source for ``args.task``: the one kept from its first decision, else a cached
    download, else a probe of the URL; with the path of the kept choice (None when this run
    decides) and the reason."""
    from reap.ch7a.download import cache_path, is_reachable, registry_url
    from reap.ch7a.source import choice_path, recorded_choice

    kept = recorded_choice(args.cache_dir, args.task)
    if kept is not None:
        say(
            f"ch7a-source {args.task}: source auto -> {kept['source']}, as decided on {kept['decided']} "
            f"({kept['reason']}); kept in {choice_path(args.cache_dir, args.task)}, delete it to choose again"
        )
        return kept["source"], str(choice_path(args.cache_dir, args.task)), kept["reason"]
    url = args.url or registry_url(args.task)
    if cache_path(args.cache_dir, args.task, url).exists():
        source, reason = "download", f"{url} is in the cache"
    elif is_reachable(url):
        source, reason = "download", f"{url} answered"
    else:
        source, reason = "generate", f"{url} did not answer"
    say(f"ch7a-source {args.task}: source auto -> {source} ({reason})")
    return source, None, reason


def _ch7a_source(args) -> None:
    from reap.ch7a.download import DownloadError, fetch, registry_url, sha256
    from reap.ch7a.generate import generate_raw
    from reap.ch7a.source import download_record, record_choice, sidecar_path, write_sidecar

    t0 = time.perf_counter()
    source, kept, reason = _auto_source(args) if args.source == "auto" else (args.source, None, "")
    needs_url = source == "download" or args.source == "auto"  # auto's kept choice names the URL it probed
    url = (args.url or registry_url(args.task)) if needs_url else None
    if source == "download":
        try:
            cached = fetch(args.task, args.cache_dir, url=url, expected_sha256=args.expected_sha256)
        except DownloadError as error:
            if kept is None:
                raise
            raise DownloadError(f"{error}\n  (auto chose download earlier, as {kept} records)") from None
        _link_or_copy(cached, Path(args.out))
        write_sidecar(args.out, download_record(url, sha256(args.out)))
        say(f"ch7a-source {args.task}: robomimic ph dataset {cached}, {time.perf_counter() - t0:.1f} s -> {args.out}")
    else:
        sidecar_path(args.out).unlink(missing_ok=True)  # a download's record, from an earlier run
        s = generate_raw(args.task, args.demos, args.seed, args.out)
        say(
            f"ch7a-source {args.task}: {s['demos']} scripted demonstrations in {s['attempts']} attempts "
            f"(mean {s['mean_length']:.0f} steps), seed {args.seed}, {time.perf_counter() - t0:.1f} s -> {args.out}"
        )
    if args.source == "auto" and kept is None:  # the raw file exists: keep the choice that made it
        path = record_choice(args.cache_dir, args.task, source, url, reason)
        say(f"ch7a-source {args.task}: auto's choice ({source}) kept in {path}; later runs read it")


def _ch7a_obs(args) -> None:
    from reap.ch7a.observations import states_to_obs

    t0 = time.perf_counter()
    s = states_to_obs(args.raw, args.out, **keywords(args, "image_size", "demos", "valid_fraction", "seed"))
    seconds = time.perf_counter() - t0
    say(
        f"ch7a-obs: {s['demos']} {s['source']} demonstrations ({s['train']} train, {s['valid']} valid), "
        f"{s['frames']} frames at {args.image_size} px, {s['frames'] / seconds:.1f} frames/s -> {args.out}"
    )


def _ch7a_train(args) -> None:
    from reap.ch7a.train import train_ch7a_pipeline
    from reap.ch7a.tune import apply_ch7a_params

    spec = tuned_spec(args, apply_ch7a_params)
    m = train_ch7a_pipeline(args.task, args.pipeline, spec, args.obs, args.seed, args.out_dir)
    last = m["epochs"][-1] if m["epochs"] else {}
    say(
        f"ch7a-train {args.task} {args.pipeline} seed {args.seed}: {len(m['epochs'])} epoch(s), "
        f"train loss {last.get('train_loss', float('nan')):.4g}, val loss {last.get('val_loss', float('nan')):.4g}, "
        f"{m['data']['train_windows']} windows, {m['parameters']:,} parameters, {m['seconds']:.0f} s -> {m['model_path']}"
    )


def _ch7a_tune(args) -> None:
    from reap.ch7a.tune import tune_ch7a_pipeline

    run_tune(args, tune_ch7a_pipeline, f"ch7a-tune {args.task}", task=args.task, obs_path=args.obs)


def _ch7a_evaluate(args) -> None:
    from reap.ch7a.evaluate import evaluate_ch7a

    r = evaluate_ch7a(
        args.model, args.obs, args.out, args.trace, episodes=args.episodes, episode_seed=args.episode_seed,
        horizon=args.horizon, num_inference_steps=args.num_inference_steps, first_episode=args.first_scene,
        round_index=args.round, plan=round_plan_arg(args),
    )  # fmt: skip
    say(
        f"ch7a-evaluate {r['task']} {r['pipeline']} seed {r['seed']}: {sum(r['successes'])}/{r['episodes']} "
        f"succeeded (horizon {r['horizon']}), {r['inference_ms_mean'] or 0:.1f} ms per policy call, "
        f"{r['seconds']:.0f} s -> {args.out}"
    )


def _ch7a_table(args) -> None:
    from reap.ch7a.analysis import make_table

    rows = make_table(args.evals, args.out_csv, args.out_md, tasks=args.tasks)
    say(f"ch7a-table: {len(rows)} rows from {len(args.evals)} evaluations -> {args.out_md}")


def _ch7a_figures(args) -> None:
    from reap.ch7a.analysis import make_slot_figure, make_slot_sequence_figure
    from reap.ch7a.tasks import SEQUENCE_FIGURE
    from reap.ch7a.tasks import task as task_of

    out = Path(args.out_dir)
    if len(args.traces) != len(args.tasks) or args.sequence_task not in args.tasks:
        raise SystemExit("ch7a-figures: one trace per task, and --sequence-task among --tasks")
    for task, trace in zip(args.tasks, args.traces, strict=True):
        stem = task_of(task).figure
        make_slot_figure(trace, out / f"{stem}.png", out / f"{stem}.pdf", task=task, top_k=args.top_k)
    task = args.sequence_task
    make_slot_sequence_figure(
        args.traces[args.tasks.index(task)], out / f"{SEQUENCE_FIGURE}.png", out / f"{SEQUENCE_FIGURE}.pdf",
        slot=args.slot, frames=args.frames, top_k=args.top_k, task=task,
    )  # fmt: skip
    say(f"ch7a-figures: slot figures of {', '.join(args.tasks)} and one {task} slot across an episode -> {out}")


TASKS = ("lift", "can", "square")
TASK = arg("--task", choices=TASKS)
OBS = arg("--obs", help="the task's observation file (ch7a-obs)")

COMMANDS = (
    command(
        "ch7a-source",
        "one task's raw robomimic dataset: downloaded (cached) or generated",
        _ch7a_source,
        TASK,
        arg("--source", choices=("auto", "download", "generate")),
        arg("--cache-dir", help="where downloads are kept (outside results/)"),
        arg("--url", default=None, help="instead of robomimic's registry URL (e.g. a file:// mirror)"),
        arg("--expected-sha256", default=None),
        arg("--demos", type=int, help="scripted demonstrations to record (generate)"),
        arg("--seed", type=int),
        arg("--out"),
    ),
    command(
        "ch7a-obs",
        "render a raw dataset's states into robomimic's image dataset",
        _ch7a_obs,
        arg("--raw"),
        arg("--image-size", type=int),
        arg("--demos", type=int, default=None, help="convert the first N demonstrations only"),
        arg("--valid-fraction", type=float),
        arg("--seed", type=int),
        arg("--out"),
    ),
    command(
        "ch7a-train",
        "behavioural cloning of one Table 7.1 pipeline on one task, one seed",
        _ch7a_train,
        TASK,
        arg("--pipeline"),
        arg("--spec", help='{"model": {encoder, head}, "train": {...}}, as JSON'),
        OBS,
        arg("--seed", type=int),
        arg("--out-dir"),
        TUNED,
    ),
    command(
        "ch7a-tune",
        "Optuna study of one pipeline on one task; writes tuned.yaml",
        _ch7a_tune,
        tune_args(
            spec_help="the pipeline's spec, as JSON",
            space_help="search space, as JSON (keys like head.n_bins, train.lr)",
            tune_help="n_trials, seed, pruner, objective (val_action_mse | val_loss), storage, as JSON",
        ),
        TASK,
        OBS,
    ),
    command(
        "ch7a-evaluate",
        "roll a trained pipeline out on its task's shared episodes",
        _ch7a_evaluate,
        arg("--model"),
        arg("--obs", help="the task's observation file: the environment it was recorded in"),
        arg("--episodes", type=int),
        arg("--episode-seed", type=int, help="initial states shared by every pipeline"),
        arg("--horizon", type=int, help="steps before an episode counts as failed"),
        arg("--num-inference-steps", type=int, default=None, help="Diffusion Policy denoising steps"),
        ROUND_ARGS,
        arg("--out", help="the round's record (eval.json of a single round)"),
        arg("--trace", default=None, help="episode 0's frames and slot plans (.npz); only the round that holds it"),
    ),
    command(
        "ch7a-table",
        "Table 7.1 from the evaluations",
        _ch7a_table,
        arg("--evals", nargs="+"),
        arg("--tasks", nargs="+", help="column order"),
        arg("--out-csv"),
        arg("--out-md"),
    ),
    command(
        "ch7a-figures",
        "Figs 7.6-7.9: the top-scoring patches of the RepL slots",
        _ch7a_figures,
        arg("--traces", nargs="+", help="a RepL pipeline's evaluation trace per task"),
        arg("--tasks", nargs="+", choices=TASKS),
        arg("--sequence-task", default="square", help="Fig 7.9's task"),
        arg("--slot", type=int, default=1, help="Fig 7.9's slot (0-based; the thesis shows the second)"),
        arg("--frames", type=int, default=8),
        arg("--top-k", type=int, default=3),
        arg("--out-dir"),
    ),
)
