"""``fastslow bench``: the benchmark suite, ours against baselines in the same run.

Groups: ``model`` (batched ensemble vs a per-member loop; FLOP rate vs matmul),
``planner`` (ours vs TorchRL's ``CEMPlanner``; iCEM; bfloat16), ``sac`` (our update vs
TorchRL's reference and a plain-PyTorch one), ``collect`` (our fast-mode pipeline vs a
raw gymnasium loop), ``e2e`` (the quickstart recipe: steps/s and where the time goes),
``e2e_paper`` (every reduced paper recipe: hours, so only when asked for by name
with ``--only e2e_paper``) and ``peers`` (model-free SAC on HalfCheetah end to end:
ours vs TorchRL's sota-implementations loop and Stable-Baselines3; ``--only peers``,
``pip install -e '.[peers]'``) and ``device`` (the model, SAC and planner on a GPU
against the CPU: equal results and speed; ``--only device``, where CUDA is). The result
is written as JSON (``{"machine":
{date, source, cpu, threads, …}, "command": …, "results": [{name, unit, ours,
baseline, baseline_name, ratio}, …]}``, an entry with ``measured`` figures and a
``failed`` flag where it has them) and printed as a table; ``ratio > 1`` means ours is
better, ``None`` where no ratio means anything (a failed entry among them).
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Callable, Sequence
from pathlib import Path

from fastslow.bench.common import Result, machine_info

__all__ = ["DEFAULT_GROUPS", "GROUPS", "format_table", "run_suite"]


def _model(quick: bool) -> list[Result]:
    from fastslow.bench.model import run

    return run(quick=quick)


def _planner(quick: bool) -> list[Result]:
    from fastslow.bench.planner import run

    return run(quick=quick)


def _sac(quick: bool) -> list[Result]:
    from fastslow.bench.sac import run

    return run(quick=quick)


def _collect(quick: bool) -> list[Result]:
    from fastslow.bench.collect import run

    return run(quick=quick)


def _e2e(quick: bool) -> list[Result]:
    from fastslow.bench.e2e import run

    return run(quick=quick)


def _peers(quick: bool) -> list[Result]:
    from fastslow.bench.peers import run

    return run(quick=quick)


def _device(quick: bool) -> list[Result]:
    from fastslow.bench.device import run

    return run(quick=quick)


def _e2e_paper(quick: bool) -> list[Result]:
    from fastslow.bench.e2e import run_paper

    return run_paper(quick=quick)


#: Group name -> runner.
GROUPS: dict[str, Callable[[bool], list[Result]]] = {
    "model": _model,
    "planner": _planner,
    "sac": _sac,
    "collect": _collect,
    "e2e": _e2e,
    "e2e_paper": _e2e_paper,
    "peers": _peers,
    "device": _device,
}

#: The groups a plain ``fastslow bench`` runs (``e2e_paper`` takes hours, ``peers``
#: about ten minutes and the ``peers`` extra).
DEFAULT_GROUPS = ("model", "planner", "sac", "collect", "e2e")


def run_suite(
    groups: Sequence[str] | None = None,
    *,
    quick: bool = False,
    out: str | Path | None = None,
    threads: int | None = None,
) -> dict[str, object]:
    """Run benchmark groups and optionally write the JSON report.

    Args:
        groups: Group names (default: :data:`DEFAULT_GROUPS`).
        quick: A smaller, faster version (for CI).
        out: Where to write the JSON report; ``None`` writes nothing.
        threads: ``torch.set_num_threads`` for the whole suite, ours and baselines
            alike, and for the recipes the e2e groups run (``None`` keeps torch's
            default). One thread leaves the other cores to other work.

    Returns:
        The report.
    """
    import torch

    from fastslow.perf import tune_malloc

    names = list(groups) if groups else list(DEFAULT_GROUPS)
    unknown = [g for g in names if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown benchmark group(s) {unknown}; known: {list(GROUPS)}")
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads: expected an integer >= 1, got {threads}")
        torch.set_num_threads(threads)
    tune_malloc()
    machine = machine_info()  # at the start: the code and date the run began with
    results = [r for g in names for r in GROUPS[g](quick)]
    command = " ".join(
        ["fastslow bench --only", *names]
        + (["--quick"] if quick else [])
        + ([f"--threads {threads}"] if threads is not None else [])
    )
    report = {
        "machine": machine,
        "ended": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "quick": quick,
        "results": [r.as_dict() for r in results],
    }
    if out is not None:
        Path(out).write_text(json.dumps(report, indent=2) + "\n")
    return report


def _ratio(value: float | None) -> str:
    return f"{value:6.2f}" if value is not None else f"{'-':>6s}"


def format_table(report: dict[str, object]) -> str:
    """The report as a fixed-width table."""
    rows = report["results"]
    assert isinstance(rows, list)
    head = f"{'name':44s} {'ours':>12s} {'baseline':>12s} {'ratio':>6s}  unit / baseline"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r['name']:44s} {r['ours']:12.4g} {r['baseline']:12.4g} "
            f"{_ratio(r['ratio'])}  {r['unit']} vs {r['baseline_name']}"
        )
        if r.get("failed"):
            lines.append(" " * 4 + str(r.get("note", "FAILED")))
        if r.get("profile"):
            shares = sorted(r["profile"].items(), key=lambda kv: -kv[1])
            lines.append(" " * 4 + "time: " + ", ".join(f"{k} {v:.0%}" for k, v in shares))
    return "\n".join(lines)
