"""The ``fastslow`` command line: run recipes, print resolved configs and the key reference.

Exit status: 0 on success, 1 when a run stops on a non-finite loss, 2 on a bad recipe,
override or run directory (a one-line message, no traceback), 130 when stopped with
Ctrl-C (after a final checkpoint; the run directory stays readable and resumable).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from fastslow import __version__

__all__ = ["main"]

EPILOG = """\
examples:
  fastslow run recipes/quickstart.yaml
  fastslow run recipes/quickstart.yaml run.seed=3 agent.total_steps=35000
  fastslow run recipes/quickstart_scratch.yaml 'env.shifts=[{at_step: 1000, gravity: 5.0}]'
  fastslow run --resume runs/quickstart-s0-20261212-101500-000
  fastslow run recipes/paper/fig6_sac_reduced.yaml --init-from runs/fig5_sac_reduced/s0
  fastslow run --resume runs/quickstart-s0-20261212-101500-000 agent.total_steps=40000
  fastslow config recipes/quickstart.yaml logging.wandb.enabled=true
  fastslow reference > keys.md

overrides are KEY=VALUE with a dotted KEY (section.key, lists indexed by number:
env.shifts.0.gravity=5) and a YAML VALUE (3, 1e-3, true, null, [a, b]).
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fastslow",
        description="Agents that think fast (model-based SAC) and slow (CEM planning) on "
        "one learned dynamics model. Runs recipes: typed YAML files under recipes/.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"fastslow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run a recipe and write a run directory",
        description="Load RECIPE, apply overrides, validate, and run its agent. Writes "
        "<logging.root_dir>/<run name>/ with config.yaml (the resolved recipe), "
        "metrics.jsonl, run.json and checkpoints/ (every checkpoint.every steps and at "
        "the end); with logging.wandb.enabled=true also a W&B run (offline unless "
        "logging.wandb.mode=online). With --resume RUN_DIR instead of RECIPE, continue "
        "that run from its last good checkpoint (only agent.total_steps may be "
        "overridden). Ctrl-C finishes the episode, saves a checkpoint and stops.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("recipe", metavar="RECIPE", nargs="?", help="recipe YAML file")
    run.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides")
    run.add_argument(
        "--resume", metavar="RUN_DIR", help="continue this run from its last good checkpoint"
    )
    run.add_argument(
        "--init-from",
        metavar="RUN_DIR",
        help="start from another run's last checkpoint (same as run.init_from=RUN_DIR): "
        "its model, D_real, SAC and step count",
    )
    run.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    config = sub.add_parser(
        "config",
        help="print the resolved config of a recipe",
        description="Load RECIPE, apply overrides, validate, and print the resolved "
        "config as YAML (every key, defaults filled in). Runs nothing.",
        epilog="examples:\n"
        "  fastslow config recipes/quickstart.yaml\n"
        "  fastslow config recipes/quickstart.yaml logging.wandb.enabled=true run.seed=3\n"
        "  fastslow config recipes/paper/fig7_combined_cpu.yaml env.shifts.0.gravity=4.81\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    config.add_argument("recipe", metavar="RECIPE", help="recipe YAML file")
    config.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="dotted overrides")

    sweep = sub.add_parser(
        "sweep",
        help="run a recipe over seeds and a grid of overrides (local processes or Ray)",
        description="Expand RECIPE over --seeds and every --grid KEY=V1,V2 (their "
        "product) into runs named for what differs (<root>/<recipe stem>/gravity=6.81-s0), "
        "and run them as separate processes: --jobs at a time on this machine, or as Ray "
        "tasks (--launcher ray; a local instance, or --address of a cluster). Launched "
        "again, it skips finished runs, resumes stopped ones and reports failed ones.",
        epilog="examples:\n"
        "  fastslow sweep recipes/paper/fig5_sac_reduced.yaml --seeds 0 1 2 --jobs 2\n"
        "  fastslow sweep recipes/paper/fig7_sac_reduced.yaml --seeds 0 1 2 \\\n"
        "      --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81\n"
        "  fastslow sweep recipes/quickstart.yaml --seeds 0 1 --launcher ray --address auto\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweep.add_argument("recipe", metavar="RECIPE", help="recipe YAML file")
    sweep.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help="overrides for all runs")
    # strings, split in main(): KEY=VALUE overrides may follow the seeds
    sweep.add_argument("--seeds", nargs="+", default=["0"], help="run.seed values (default: 0)")
    sweep.add_argument(
        "--grid", action="append", default=[], metavar="KEY=V1,V2", help="a grid axis (repeat)"
    )
    sweep.add_argument("--root", help="directory of the runs (default <root_dir>/<recipe stem>)")
    sweep.add_argument(
        "--launcher", choices=["local", "ray"], default="local", help="(default: local)"
    )
    sweep.add_argument("--jobs", type=int, help="local: runs at once (default: cores // --threads)")
    sweep.add_argument("--threads", type=int, default=1, help="torch threads per run (default: 1)")
    sweep.add_argument("--address", help="ray: address of a running cluster (default: local)")
    sweep.add_argument(
        "--retry-failed", action="store_true", help="start failed runs again (kept aside)"
    )
    sweep.add_argument("--dry-run", action="store_true", help="print the plan, run nothing")

    plot = sub.add_parser(
        "plot",
        help="the paper's figures from run directories (PNG, PDF and a table)",
        description="Plot Fig. 5, 6, 7 or 8 from RUN_DIRS (run directories, or a sweep's "
        "directory of runs): mean ± 2σ over seeds, the planner's spans shaded, and a "
        "table of the interquartile mean with a 95% bootstrap interval per agent and "
        "gravity. Writes figN.png, figN.pdf, figN.md and figN.json into --out.",
        epilog="examples:\n"
        "  fastslow plot runs/fig5_sac_reduced runs/fig5_planner_reduced --figure 5\n"
        "  fastslow plot runs/fig7_combined_reduced runs/fig7_sac_reduced --figure 7\n"
        "  fastslow plot runs/fig5_sac_cpu runs/fig5_planner_cpu --figure 5 \\\n"
        "      --out docs/results --save-data docs/results/data/fig5.csv\n"
        "  fastslow plot --from-data docs/results/data/fig5.csv --figure 5 --out plots\n"
        "  fastslow plot --from-data docs/results/data/sac50k.csv --figure 5 --name sac50k \\\n"
        "      --reference docs/results/data/sac50k_sb3.csv --out docs/results/sac50k_cpu\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    plot.add_argument("runs", nargs="*", metavar="RUN_DIR", help="run or sweep directories")
    plot.add_argument("--figure", type=int, required=True, choices=[5, 6, 7, 8])
    plot.add_argument("--out", default="plots", help="output directory (default plots/)")
    plot.add_argument("--save-data", metavar="CSV", help="also write the runs' evaluations as CSV")
    plot.add_argument("--from-data", metavar="CSV", help="plot from such a CSV instead of RUN_DIRS")
    plot.add_argument("--name", help="name of the files and data set (default figN; e.g. sac50k)")
    plot.add_argument(
        "--reference",
        metavar="CSV",
        help="Fig. 5: a peer's evaluations (columns label, seed, step, eval_return) drawn "
        "dashed beside ours, one table row per label",
    )

    bench = sub.add_parser(
        "bench",
        help="run the benchmark suite (ours vs baselines, same run) and write JSON",
        description="Run the benchmarks; write fastslow-bench.json into the current "
        "directory and print a table. ratio > 1 means ours is better.",
    )
    bench.add_argument("--quick", action="store_true", help="a smaller version, for CI")
    bench.add_argument(
        "--only",
        nargs="+",
        metavar="GROUP",
        help="groups to run: model planner sac collect e2e (the default set), e2e_paper "
        "(every reduced paper recipe end to end: hours), peers (model-free SAC on "
        "HalfCheetah, ours vs TorchRL's sota loop and SB3: minutes; pip install -e "
        "'.[peers]') and device (CUDA correctness and timings on a GPU; without one, a "
        "single failed entry says so)",
    )
    bench.add_argument("--out", default="fastslow-bench.json", help="JSON report path")
    bench.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="torch threads for ours, the baselines and the e2e recipes alike (default: "
        "torch's); the report records it",
    )

    pkg = sub.add_parser(
        "package",
        help="make a packaged pretrained checkpoint (run.init_from: pretrained:NAME)",
        description="Make a small checkpoint of a pretraining run's last good checkpoint "
        "inside the package (fastslow/data/pretrained/NAME.pt, with a provenance sidecar "
        "NAME.json holding its sha256): the learner whole, the newest D_real "
        "transitions, no D_art. Runs start from it with run.init_from=pretrained:NAME "
        "(with --out DIR: run.init_from=DIR/NAME.pt).",
        epilog="examples:\n  fastslow package runs/fig5_sac_cpu/s1 halfcheetah-mbpo-30k\n"
        "  fastslow package runs/fig5_sac_cpu/s0 fig5_sac_cpu-s0 --keep-real 30000 "
        "--out docs/results/pretrained",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    pkg.add_argument("run_dir", help="the pretraining run directory (model-based SAC)")
    pkg.add_argument("name", help="the package name, e.g. halfcheetah-mbpo-30k")
    pkg.add_argument(
        "--keep-real",
        type=int,
        default=10_000,
        metavar="N",
        help="newest D_real rows kept (default: 10000)",
    )
    pkg.add_argument(
        "--out",
        metavar="DIR",
        help="write DIR/NAME.pt and its sidecar instead of into the package "
        "(run.init_from=DIR/NAME.pt)",
    )

    ref = sub.add_parser(
        "reference",
        help="print every recipe key (type, default, bounds, meaning, paper source)",
        description="Print the recipe key reference as Markdown (docs/recipes.md holds it).",
    )
    ref.add_argument(
        "--update",
        metavar="FILE",
        help="rewrite the block between the reference markers of FILE instead",
    )
    return parser


def _fail(message: str) -> int:
    print(f"fastslow: error: {message}", file=sys.stderr)
    return 2


def _update_reference(path: str, text: str) -> int:
    import re

    file = Path(path)
    old = file.read_text(encoding="utf-8")
    pattern = re.compile(r"(<!-- reference:start[^>]*-->\n).*?(<!-- reference:end -->)", re.S)
    if not pattern.search(old):
        return _fail(f"{path}: no <!-- reference:start --> ... <!-- reference:end --> block")
    file.write_text(pattern.sub(lambda m: m.group(1) + text + m.group(2), old), encoding="utf-8")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import os

    from fastslow.config import ConfigError
    from fastslow.experiments.sweep import (
        LocalLauncher,
        RayLauncher,
        SweepError,
        plan_sweep,
        run_sweep,
        stopped,
    )

    try:
        sweep_dir, points = plan_sweep(
            args.recipe,
            overrides=args.overrides,
            seeds=args.seeds,
            grid=args.grid,
            root=args.root,
            retry_failed=args.retry_failed,
        )
        if args.launcher == "ray":
            launcher: LocalLauncher | RayLauncher = RayLauncher(args.address, args.threads)
        else:
            jobs = args.jobs or max(1, (os.cpu_count() or 1) // args.threads)
            launcher = LocalLauncher(jobs, args.threads)
    except (SweepError, ConfigError) as exc:
        return _fail(str(exc))
    if args.dry_run:
        for p in points:
            print(f"{p.action:7s} {p.path}  {' '.join(p.overrides)}")
        return 0
    try:
        run_sweep(args.recipe, points, launcher, sweep_dir=sweep_dir)
    except KeyboardInterrupt:
        print("fastslow: sweep interrupted; launch it again to go on", file=sys.stderr)
        return 130
    halted = [p for p in points if stopped(p.rc)]
    failed = [
        p for p in points if (p.rc not in (None, 0) and not stopped(p.rc)) or p.action == "failed"
    ]
    ran = sum(p.rc == 0 for p in points)
    skipped = sum(p.action == "skip" for p in points)
    print(
        f"sweep {sweep_dir}: {ran} ran, {skipped} skipped, {len(failed)} failed"
        + (f", {len(halted)} stopped (launch it again to resume)" if halted else "")
    )
    return 1 if failed else 130 if halted else 0


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def _as_typed(overrides: list[str], typed: Sequence[str]) -> list[str]:
    """``overrides`` in the order they stand in ``typed``: the last of one key wins."""
    where: dict[str, list[int]] = {}
    for i, token in enumerate(typed):
        where.setdefault(token, []).append(i)
    # each occurrence of a token takes its own position, first to first
    taken: dict[str, int] = {}
    keyed = []
    for token in overrides:
        n = taken.get(token, 0)
        taken[token] = n + 1
        spots = where.get(token, [])
        keyed.append((spots[n] if n < len(spots) else len(typed), token))
    return [token for _, token in sorted(keyed, key=lambda kt: kt[0])]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fastslow`` command.

    Args:
        argv: Arguments without the program name; ``None`` reads ``sys.argv``.

    Returns:
        The exit status.
    """
    from fastslow.config import ConfigError, load_config, reference_markdown, to_yaml

    parser = _parser()
    # parse_known_args lets overrides stand after options (`run R --no-progress a=1`).
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    unknown = [
        e for e in extra if e.startswith("-") or args.command in ("reference", "bench", "package")
    ]
    if args.command == "plot" and extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command == "sweep" and any("=" not in e for e in extra):
        parser.error(f"unrecognized arguments: {' '.join(e for e in extra if '=' not in e)}")
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if extra:
        args.overrides = [*args.overrides, *extra]
    if args.command == "sweep":
        # `--seeds 0 1 key=value`: argparse hands the overrides to --seeds (nargs="+")
        moved = [t for t in args.seeds if "=" in t]
        seeds = [t for t in args.seeds if "=" not in t]
        bad = [t for t in seeds if not _is_int(t)]
        if bad or not seeds:
            parser.error(
                f"--seeds: expected integers (run.seed values), got "
                f"{', '.join(repr(t) for t in bad) if bad else 'none'}"
            )
        args.seeds = [int(t) for t in seeds]
        typed = sys.argv[1:] if argv is None else argv
        args.overrides = _as_typed([*args.overrides, *moved], typed)
    if args.command == "reference":
        if args.update:
            return _update_reference(args.update, reference_markdown())
        sys.stdout.write(reference_markdown())
        return 0
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "package":
        from fastslow.experiments.package import export_pretrained
        from fastslow.experiments.pretrained import InitError

        try:
            path = export_pretrained(
                args.run_dir,
                args.name,
                keep_real=args.keep_real,
                out_dir=None if args.out is None else Path(args.out),
            )
        except (InitError, ValueError) as exc:
            return _fail(str(exc))
        meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
        size = path.stat().st_size / 1e6
        ret = meta["eval_return"]
        ret_text = "none logged" if ret is None else f"{ret:.1f}"
        print(
            f"wrote {path} ({size:.1f} MB): step {meta['steps']}, eval return {ret_text}, "
            f"{meta['kept_real_transitions']} D_real rows"
        )
        return 0
    if args.command == "plot":
        from fastslow.experiments.figures import PlotError, plot_figure

        if bool(args.runs) == bool(args.from_data):
            parser.error("plot takes RUN_DIRS or --from-data CSV (one of them)")
        try:
            plotted = plot_figure(
                args.runs,
                args.figure,
                args.out,
                save_data=args.save_data,
                from_data=args.from_data,
                name=args.name,
                reference=args.reference,
            )
        except (PlotError, ConfigError) as exc:
            return _fail(str(exc))
        print(plotted["markdown"], end="")
        print("wrote " + ", ".join(str(f) for f in plotted["files"]))
        return 0
    if args.command == "bench":
        from fastslow.bench import format_table, run_suite

        try:
            report = run_suite(args.only, quick=args.quick, out=args.out, threads=args.threads)
        except ValueError as exc:
            return _fail(str(exc))
        print(format_table(report))
        print(f"wrote {args.out}")
        return 0
    resume = getattr(args, "resume", None)
    if resume is not None and args.recipe is not None:
        if "=" not in args.recipe:
            parser.error("give either RECIPE or --resume RUN_DIR, not both")
        args.overrides = [args.recipe, *args.overrides]  # `--resume DIR key=value`
    elif args.recipe is None and resume is None:
        parser.error("the following arguments are required: RECIPE (or --resume RUN_DIR)")
    if getattr(args, "init_from", None):
        if resume is not None:
            parser.error("--init-from starts a new run; --resume continues one")
        args.overrides = [*args.overrides, f"run.init_from={args.init_from}"]
    cfg = None
    if resume is None:
        try:
            cfg = load_config(args.recipe, args.overrides)
        except ConfigError as exc:
            return _fail(str(exc))
    if args.command == "config":
        assert cfg is not None  # `config` has no --resume, so the recipe was loaded above
        sys.stdout.write(to_yaml(cfg))
        return 0

    from fastslow.experiments.runner import (
        NonFiniteLossError,
        RunError,
        resume_experiment,
        run_experiment,
    )
    from fastslow.perf import tune_malloc

    tune_malloc()

    warnings.filterwarnings("ignore", message=".*compiler attribute 'settotalmass'.*")
    progress = False if args.no_progress else None
    try:
        if cfg is None:
            assert resume is not None  # only --resume leaves cfg unset
            result = resume_experiment(resume, overrides=list(args.overrides), progress=progress)
        else:
            result = run_experiment(
                cfg, recipe=args.recipe, overrides=list(args.overrides), progress=progress
            )
    except (FileExistsError, ConfigError) as exc:
        return _fail(str(exc))
    except RunError as exc:
        print(f"fastslow: error: {exc}", file=sys.stderr)
        return 1 if isinstance(exc, NonFiniteLossError) else 2
    except KeyboardInterrupt:
        print(
            "fastslow: interrupted; the run directory keeps what was written "
            "(continue it with `fastslow run --resume RUN_DIR`)",
            file=sys.stderr,
        )
        return 130
    summary = ", ".join(
        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.summary.items()
    )
    print(f"run finished: {result.run_dir.path}")
    if summary:
        print(f"  {summary}")
    curve = result.run_dir.path / "curve.png"
    if curve.exists():
        print(f"  learning curve: {curve}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
