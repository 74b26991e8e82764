"""The benchmark report: ``report.md``, a self-contained ``report.html`` and the PNGs.

The HTML needs no network: its CSS is inline, its images are embedded as base64 ``data:``
URIs, it loads no script or font. Both documents are rendered from the same list of blocks,
so they say the same thing; the leaderboard is ``<table id="leaderboard">`` with one row
(``<tr data-agent=…>``) per agent (one table per budget, ``id="leaderboard-<K>"``, where a
task ran at several budgets of K episodes per waypoint).

Example:
    >>> from waypoint_rl.bench import write_report
    >>> paths = write_report(["results.jsonl"], "report")  # doctest: +SKIP
    >>> paths.html  # doctest: +SKIP
    PosixPath('report/report.html')
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from waypoint_rl._extras import require
from waypoint_rl.bench.aggregate import (
    REFERENCE_AGENT,
    Curve,
    LeaderRow,
    Provenance,
    Results,
    budget_text,
    check_task_names_poolable,
    leaderboard,
    load_results,
    probability_of_improvement,
    provenance,
    reference_table,
    task_table,
    training_curve,
    wallclock,
)
from waypoint_rl.bench.results import EVAL_SEED

DASH = "—"
#: How a task's success rule (``TaskSpec.success``) reads in the report: only where some task
#: of the report counts success at the last step (the rule is "any" otherwise, and reports
#: of such results read as they did before the rule was recorded).
SUCCESS_TEXT = {"any": "at any step", "final": "at the last step"}
#: The agents whose runs leave a frame strip (:mod:`waypoint_rl.bench.strips`), in the
#: order the report prefers them.
STRIP_AGENTS = ("ours", "ours-paper")


def _rules_shown(prov: Provenance) -> bool:
    """Whether the report names each task's success rule: some task counts it at the end."""
    return any(b.get("success", "any") != "any" for b in prov.budgets)


# ---------------------------------------------------------------------------- blocks
@dataclass
class Table:
    """A table block: header cells, rows of cells (text), an optional HTML id and the
    column indices to right-align."""

    headers: list[str]
    rows: list[list[str]]
    id: str | None = None
    numeric: set[int] = field(default_factory=set)
    row_keys: list[str] | None = None  # data-agent of each row (HTML)


Block = tuple[
    str, Any
]  # ("h1"|"h2"|"h3"|"p"|"code"|"list", text) | ("table", Table) | ("img", (file, alt))

#: One section of the report: its blocks, and the PNGs it wrote, by file name.
Section = tuple[list[Block], dict[str, bytes]]


def _inline_html(text: str) -> str:
    """Escape text for HTML, turning `code` spans into <code>."""
    parts = re.split(r"`([^`]*)`", text)
    return "".join(
        f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p) for i, p in enumerate(parts)
    )


def _md_text(text: str) -> str:
    """Text for Markdown with ``<`` escaped outside `code` spans, so a task or agent name
    holding a tag (``<script>``) is shown, never interpreted, as the HTML report does."""
    parts = re.split(r"(`[^`]*`)", text)
    return "".join(p if i % 2 else p.replace("<", "&lt;") for i, p in enumerate(parts))


def _md_cell(text: str) -> str:
    return _md_text(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as GitHub-flavoured Markdown (images by relative file name)."""
    out: list[str] = []
    for kind, value in blocks:
        if kind in ("h1", "h2", "h3"):
            out.append("#" * int(kind[1]) + " " + _md_text(value))
        elif kind == "p":
            out.append(_md_text(value))
        elif kind == "code":
            out.append("```\n" + value.rstrip("\n") + "\n```")
        elif kind == "list":
            out.append("\n".join(f"- {_md_text(item)}" for item in value))
        elif kind == "img":
            file, alt = value
            out.append(f"![{_md_text(alt)}]({file})")
        elif kind == "table":
            t: Table = value
            lines = ["| " + " | ".join(_md_cell(h) for h in t.headers) + " |"]
            lines.append(
                "|"
                + "|".join("---:" if i in t.numeric else "---" for i in range(len(t.headers)))
                + "|"
            )
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in t.rows]
            out.append("\n".join(lines))
        else:  # pragma: no cover - programming error
            raise ValueError(kind)
    return "\n\n".join(out) + "\n"


_CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2330;
       max-width: 1180px; margin: 2em auto; padding: 0 1.2em; }
h1 { font-size: 1.7em; margin-bottom: .2em; }
h2 { margin-top: 1.8em; border-bottom: 1px solid #d6dae1; padding-bottom: .2em; }
h3 { margin-top: 1.4em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .92em; }
th, td { border: 1px solid #d6dae1; padding: .3em .65em; text-align: left; vertical-align: top; }
th { background: #f1f3f6; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tbody tr:nth-child(even) { background: #fafbfc; }
code, pre { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace;
            font-size: .9em; }
pre { background: #f4f5f7; padding: .7em 1em; overflow-x: auto; border-radius: 4px; }
img { max-width: 100%; height: auto; display: block; margin: .6em 0; }
p.note { color: #4b5563; font-size: .92em; }
"""


def render_html(blocks: Sequence[Block], images: dict[str, bytes], title: str) -> str:
    """The blocks as one self-contained HTML page: inline CSS, images as data URIs."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    for kind, value in blocks:
        if kind in ("h1", "h2", "h3"):
            anchor = re.sub(r"[^a-z0-9]+", "-", value.lower()).strip("-")
            out.append(f'<{kind} id="s-{anchor}">{_inline_html(value)}</{kind}>')
        elif kind == "p":
            out.append(f"<p>{_inline_html(value)}</p>")
        elif kind == "code":
            out.append(f"<pre><code>{html.escape(value)}</code></pre>")
        elif kind == "list":
            items = "".join(f"<li>{_inline_html(i)}</li>" for i in value)
            out.append(f"<ul>{items}</ul>")
        elif kind == "img":
            file, alt = value
            data = base64.b64encode(images[file]).decode("ascii")
            out.append(
                f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}" '
                f'data-file="{html.escape(file)}">'
            )
        elif kind == "table":
            t: Table = value
            attr = f' id="{html.escape(t.id)}"' if t.id else ""
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in t.headers)
            body = []
            for n, row in enumerate(t.rows):
                key = (
                    f' data-agent="{html.escape(t.row_keys[n])}"' if t.row_keys is not None else ""
                )
                cells = "".join(
                    f'<td class="num">{_inline_html(c)}</td>'
                    if i in t.numeric
                    else f"<td>{_inline_html(c)}</td>"
                    for i, c in enumerate(row)
                )
                body.append(f"<tr{key}>{cells}</tr>")
            out.append(
                f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
            )
        else:  # pragma: no cover - programming error
            raise ValueError(kind)
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


# ---------------------------------------------------------------------------- formatting
def _f(v: float | None, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return DASH
    return f"{v:.{digits}f}"


def _ci(m: float, lo: float, hi: float, digits: int = 2) -> str:
    if math.isnan(lo) or math.isnan(hi):
        return f"{_f(m, digits)} [{DASH}]"
    return f"{_f(m, digits)} [{_f(lo, digits)}, {_f(hi, digits)}]"


def _text(v: Any) -> str:
    return DASH if v is None else str(v)


def _seconds(v: float) -> str:
    if math.isnan(v):
        return DASH
    return f"{v:.1f}" if v < 100 else f"{v:.0f}"


def _seed_list(seeds: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` → ``0-2, 5``."""
    seeds = sorted(seeds)
    out, i = [], 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        out.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ", ".join(out)


# ---------------------------------------------------------------------------- figures
def _colors(labels: Sequence[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if len(labels) <= 10 else "tab20"]
    return {label: cmap(i % cmap.N) for i, label in enumerate(labels)}


def _save(fig: Any, path: Path) -> bytes:
    import matplotlib.pyplot as plt

    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, dpi=110, format="png", metadata={"Software": None})
    plt.close(fig)
    os.replace(tmp, path)
    return path.read_bytes()


def _interval_figure(
    path: Path,
    names: Sequence[str],
    panels: Sequence[tuple[str, Sequence[float], Sequence[tuple[float, float]]]],
    colors: Sequence[Any],
    vline: float | None = None,
) -> bytes:
    """Points with horizontal CI bars, one row per name (first on top), one panel each."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(panels), figsize=(4.6 * len(panels), 0.42 * len(names) + 1.3), squeeze=False
    )
    for ax, (title, points, cis) in zip(axes[0], panels, strict=True):
        for i, (p, (lo, hi)) in enumerate(zip(points, cis, strict=True)):
            ax.errorbar(
                p,
                i,
                xerr=[[max(0.0, p - lo)], [max(0.0, hi - p)]],
                fmt="o",
                color=colors[i],
                capsize=4,
                lw=2,
            )
        if vline is not None:
            ax.axvline(vline, color="0.5", ls="--", lw=1)
        ax.set_xlim(-0.03, 1.03)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels(names if ax is axes[0][0] else [])
        ax.set_title(title, fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def _curves_figure(
    path: Path,
    curves: dict[str, list[Curve]],
    colors: dict[str, Any],
    x: str,
) -> bytes:
    """One panel per task: smoothed training success vs episodes or low-level steps."""
    import matplotlib.pyplot as plt

    tasks = list(curves)
    cols = min(3, max(1, len(tasks)))
    rows = math.ceil(max(1, len(tasks)) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows + 0.6), squeeze=False)
    handles: dict[str, Any] = {}
    for ax, task in zip(axes.flat, tasks, strict=False):
        for c in curves[task]:
            xs = c.x_episodes if x == "episodes" else c.x_steps
            m = c.mean_episodes if x == "episodes" else c.mean_steps
            se = c.se_episodes if x == "episodes" else c.se_steps
            (line,) = ax.plot(xs, m, color=colors[c.label], lw=1.8, label=c.label)
            ax.fill_between(xs, m - se, m + se, color=colors[c.label], alpha=0.18, lw=0)
            handles.setdefault(c.label, line)
        ax.set_title(task, fontsize=10)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("training episode" if x == "episodes" else "low-level env steps")
        ax.set_ylabel("success rate (smoothed)")
        ax.grid(alpha=0.3)
        if x == "steps":
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
    for ax in list(axes.flat)[len(tasks) :]:
        ax.axis("off")
    if handles:
        fig.legend(
            list(handles.values()),
            list(handles),
            loc="lower center",
            ncol=min(len(handles), 7),
            frameon=False,
        )
    fig.tight_layout(rect=(0, 0.07 if rows == 1 else 0.04, 1, 1))
    return _save(fig, path)


def _bars_figure(
    path: Path, names: Sequence[str], values: Sequence[float], colors, xlabel
) -> bytes:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 0.42 * len(names) + 1.3))
    vals = [0.0 if math.isnan(v) else v for v in values]
    ax.barh(range(len(names)), vals, color=colors)
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------------------- the report
@dataclass
class ReportPaths:
    """The files a report wrote."""

    markdown: Path
    html: Path
    images: list[Path]


def write_report(
    paths: Iterable[str | Path],
    out_dir: str | Path,
    *,
    reps: int = 10_000,
    poi_reps: int = 2_000,
    seed: int = 0,
    reference_agent: str = REFERENCE_AGENT,
    title: str | None = None,
    command: str | None = None,
    suites_file: str | Path | None = None,
    one_leaderboard: bool = False,
    pool_task_names: bool = False,
) -> ReportPaths:
    """Write ``report.md``, ``report.html`` and their PNGs into ``out_dir`` from one or more
    results files.

    Args:
        paths: results files (JSONL); later records of the same run (key and resolved
            agent config) win.
        out_dir: created if needed; existing report files are replaced.
        reps: bootstrap replications of the aggregate (IQM, mean) CIs.
        poi_reps: bootstrap replications of the probability-of-improvement CIs.
        seed: the bootstrap seed (each estimate derives its own from it and its names, so
            the same results always give the same report).
        reference_agent: the agent whose probability of improvement over each other agent
            is reported.
        title: the report's title (default: from the suites).
        command: the command line that made the report, shown in it.
        suites_file: the suites file whose ``reference`` numbers (a suite's published
            results) the report puts its runs beside (default: the packaged one; a suite
            not in it gets no such section).
        one_leaderboard: one leaderboard (and probability-of-improvement table) over every
            budget, instead of one per budget where some task ran at several; each agent's
            label keeps its budget, so no row pools two budgets.
        pool_task_names: the user's claim that runs of one task name belong together: a
            ``ValueError`` listing the fields that differ where a name has several set-ups
            (without it each set-up is a task of its own).
    """
    for name, v in (("--reps", reps), ("--poi-reps", poi_reps)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}: expected an integer >= 1, got {v!r}")
    _report_libraries()
    results = load_results(paths)
    if not results.runs:
        raise ValueError(
            f"no successful runs in {', '.join(results.sources)} "
            f"({len(results.failures)} failed); nothing to report"
        )
    if pool_task_names:
        check_task_names_poolable(results)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    blocks, images = build_report(
        results,
        out,
        reps=reps,
        poi_reps=poi_reps,
        seed=seed,
        reference_agent=reference_agent,
        title=title,
        command=command,
        suites_file=suites_file,
        one_leaderboard=one_leaderboard,
    )
    page_title = blocks[0][1]
    md = out / "report.md"
    page = out / "report.html"
    _write_text(md, render_markdown(blocks))
    _write_text(page, render_html(blocks, images, page_title))
    return ReportPaths(md, page, [out / f for f in images])


def _report_libraries() -> Any:
    """matplotlib (returned) and rliable, or the error naming the ``bench`` extra."""
    require("rliable", "bench", "waypoint-rl report (its interval estimates)")
    return require("matplotlib", "bench", "waypoint-rl report (its figures)")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def build_report(
    results: Results,
    out: Path,
    *,
    reps: int,
    poi_reps: int,
    seed: int,
    reference_agent: str,
    title: str | None,
    command: str | None,
    suites_file: str | Path | None = None,
    one_leaderboard: bool = False,
) -> tuple[list[Block], dict[str, bytes]]:
    """The report's blocks, and its PNGs (written into ``out``) by file name: its sections
    in order. One leaderboard per budget group (:attr:`Results.budget_groups`) unless
    ``one_leaderboard``."""
    _report_libraries().use("Agg")

    prov = provenance(results)
    groups = [None] if one_leaderboard else results.budget_groups
    boards = [(b, results.subset(b)) for b in groups]
    boards = [(b, sub, leaderboard(sub, reps=reps, seed=seed)) for b, sub in boards]
    order = list(dict.fromkeys(r.label for _, _, board in boards for r in board))
    colors = _colors(order)
    sections = [
        _summary_section(results, prov, title, one_leaderboard=one_leaderboard),
        _leaderboard_section(
            results, boards, colors, out, reps=reps, seed=seed, one_leaderboard=one_leaderboard
        ),
        _improvement_section(
            boards, colors, out, reference_agent=reference_agent, poi_reps=poi_reps, seed=seed
        ),
        _tasks_section(results, prov),
        _strips_section(results, out),
        _published_section(results, prov, suites_file),
        _sample_efficiency_section(results, order, colors, out),
        _wallclock_section(results, prov, colors, out),
        _failures_section(results),
        _provenance_section(results, prov, command),
    ]
    blocks: list[Block] = []
    images: dict[str, bytes] = {}
    for section_blocks, section_images in sections:
        blocks.extend(section_blocks)
        images.update(section_images)
    return blocks, images


def _summary_section(
    results: Results, prov: Provenance, title: str | None, *, one_leaderboard: bool = False
) -> Section:
    """The title, the one-paragraph summary of what was run and how it is scored, and what
    the report keeps apart (set-ups of one task name, budgets, configurations of one
    agent), where it found any."""
    suites = ", ".join(prov.suites)
    all_seeds = sorted({r["seed"] for r in results.runs})
    eval_eps = sorted({int(r["eval_episodes"]) for r in results.runs})
    blocks: list[Block] = [
        ("h1", title or f"waypoint_rl benchmark: {suites}"),
        (
            "p",
            f"{_plural(len(results.runs), 'run')}: {_agents_text(results)} x "
            f"{_plural(len(results.tasks), 'task')} x "
            f"seeds {_seed_list(all_seeds)}"
            + (
                f"; {_plural(len(results.failures), 'run')} failed (listed below)"
                if results.failures
                else ""
            )
            + f". The score of a run is its evaluation success rate: the deterministic policy "
            f"after training on {'/'.join(map(str, eval_eps))} fixed evaluation episodes "
            f"(episode i reset with seed {EVAL_SEED:_} + i, the same start states for every "
            f"agent).",
        ),
    ]
    apart = _kept_apart(results, one_leaderboard)
    if apart:
        blocks.append(
            (
                "p",
                "Kept apart: "
                + "; ".join(apart)
                + ". Runs of different set-ups, budgets or agent configurations never share a "
                "row or an average.",
            )
        )
    return blocks, {}


def _agents_text(results: Results) -> str:
    """``3 agents``, or ``3 agents (4 leaderboard entries)`` where an agent has several
    configurations or budgets."""
    agents = len({r["agent"] for r in results.runs})
    text = _plural(agents, "agent")
    if len(results.labels) > agents:
        text += f" ({len(results.labels)} leaderboard entries)"
    return text


def _kept_apart(results: Results, one_leaderboard: bool) -> list[str]:
    """What differs between runs that a name-based report would have pooled."""
    items = []
    by_fields: dict[tuple[int, tuple[str, ...]], list[str]] = {}
    for name, fields in results.task_differences.items():
        n = len(next(iter(fields.values())))  # the name's set-ups
        by_fields.setdefault((n, tuple(fields)), []).append(name)
    for (n, fields), names in by_fields.items():
        each = " each" if len(names) > 1 else ""
        items.append(
            f"{n} set-ups{each} of {', '.join(names)} (differing in {', '.join(fields)}), "
            "each a task of its own"
        )
    if len(results.budget_groups) > 1:
        how = (
            "pooled into one leaderboard (`--one-leaderboard`), each agent labelled with its budget"
            if one_leaderboard
            else "one leaderboard each"
        )
        items.append(
            f"budgets: {', '.join(budget_text(b) for b in results.budgets)} episodes per "
            f"waypoint ({how})"
        )
    for c in results.agent_configs:
        at = "" if c.budget is None else f" at {budget_text(c.budget)} episodes per waypoint"
        items.append(
            f"{c.agent} ran in {len(c.labels)} configurations{at} "
            f"({', '.join(c.keys) or 'overrides'})"
        )
    if results.duplicates:
        items.append(
            f"{_plural(len(results.duplicates), 'run')} repeated a later run (same set-up, "
            "configuration and seed, another suite) and count once"
        )
    return items


Board = tuple[float | None, Results, list[LeaderRow]]  # budget (None: all), its runs, rows


def _budget_suffix(budget: float | None) -> str:
    return "" if budget is None else f"-{budget_text(budget)}"


def _leaderboard_section(
    results: Results,
    boards: Sequence[Board],
    colors: dict[str, Any],
    out: Path,
    *,
    reps: int,
    seed: int,
    one_leaderboard: bool = False,
) -> Section:
    """The leaderboard: its table (``id="leaderboard"``) and ``leaderboard.png``; with
    several budgets one of each per budget (``id="leaderboard-<K>"``,
    ``leaderboard-<K>.png``, K episodes per waypoint)."""
    blocks: list[Block] = [
        ("h2", "Leaderboard"),
        (
            "p",
            "Agents ranked by the interquartile mean (IQM) of evaluation success over all "
            "tasks x seeds, then by the mean. Brackets: 95 % stratified bootstrap confidence "
            "intervals over runs (rliable `get_interval_estimates` with "
            f"`metrics.aggregate_iqm` / `aggregate_mean`, {reps} replications, bootstrap seed "
            f"{seed}). Every agent is listed; one without runs on every task is ranked after "
            "those with (its scores come from other tasks) and flagged in the last column.",
        ),
    ]
    if len(boards) > 1:
        blocks.append(
            (
                "p",
                "One leaderboard per training budget (episodes per waypoint): runs at "
                "different budgets are never averaged together (`--one-leaderboard` puts "
                "them in one table, each agent labelled with its budget).",
            )
        )
    elif one_leaderboard and len(results.budget_groups) > 1:
        blocks.append(
            (
                "p",
                "Every budget in one leaderboard (`--one-leaderboard`): each agent's label "
                "carries its budget (episodes per waypoint), so no row pools two budgets.",
            )
        )
    images: dict[str, bytes] = {}
    for budget, sub, board in boards:
        suffix = _budget_suffix(budget)
        if budget is not None:
            blocks.append(("h3", f"Leaderboard: {budget_text(budget)} episodes per waypoint"))
        blocks.append(
            (
                "table",
                Table(
                    [
                        "Rank",
                        "Agent",
                        "IQM success [95% CI]",
                        "Mean success [95% CI]",
                        "Tasks",
                        "Runs",
                        "Mean eval return",
                        "Note",
                    ],
                    [
                        [
                            str(r.rank),
                            r.label,
                            _ci(r.iqm, *r.iqm_ci),
                            _ci(r.mean, *r.mean_ci),
                            f"{r.tasks}/{len(sub.tasks)}",
                            str(r.runs) if r.runs == r.runs_used else f"{r.runs_used} of {r.runs}",
                            _f(r.mean_return, 1),
                            r.note or ("" if r.complete else "incomplete"),
                        ]
                        for r in board
                    ],
                    id=f"leaderboard{suffix}",
                    numeric={0, 2, 3, 4, 5, 6},
                    row_keys=[r.label for r in board],
                ),
            )
        )
        name = f"leaderboard{suffix}.png"
        images[name] = _interval_figure(
            out / name,
            [r.label for r in board],
            [
                (
                    "IQM of evaluation success (95% CI)",
                    [r.iqm for r in board],
                    [r.iqm_ci for r in board],
                ),
                (
                    "Mean evaluation success (95% CI)",
                    [r.mean for r in board],
                    [r.mean_ci for r in board],
                ),
            ],
            [colors[r.label] for r in board],
        )
        alt = "Leaderboard: IQM and mean evaluation success"
        if budget is not None:
            alt += f" at {budget_text(budget)} episodes per waypoint"
        blocks.append(("img", (name, alt)))
    return blocks, images


def _improvement_section(
    boards: Sequence[Board],
    colors: dict[str, Any],
    out: Path,
    *,
    reference_agent: str,
    poi_reps: int,
    seed: int,
) -> Section:
    """The probability of improvement of ``reference_agent`` over every other agent: its
    table (``id="improvement"``) and ``improvement.png``, or a note that there is none;
    with several budgets one of each per budget (``-<K>`` suffixed)."""
    blocks: list[Block] = [("h2", f"Probability of improvement of {reference_agent}")]
    images: dict[str, bytes] = {}
    per_board = [
        (
            budget,
            probability_of_improvement(
                sub, reference_agent=reference_agent, reps=poi_reps, seed=seed
            ),
        )
        for budget, sub, _ in boards
    ]
    if not any(poi for _, poi in per_board):
        blocks.append(
            ("p", f"No runs of {reference_agent} together with another agent: nothing to compare.")
        )
        return blocks, images
    blocks.append(
        (
            "p",
            f"P({reference_agent} > X): the probability that a run of {reference_agent} "
            "scores higher than a run of X on the same task (Mann-Whitney U statistic), "
            "averaged over their common tasks (rliable `metrics.probability_of_improvement`; "
            f"95 % stratified independent bootstrap CIs, {poi_reps} replications, seed "
            f"{seed}). Above 0.5: {reference_agent} is better."
            + (" One table per training budget." if len(per_board) > 1 else ""),
        )
    )
    for budget, poi in per_board:
        suffix = _budget_suffix(budget)
        if budget is not None:
            blocks.append(("h3", f"Improvement: {budget_text(budget)} episodes per waypoint"))
        if not poi:
            blocks.append(
                (
                    "p",
                    f"No runs of {reference_agent} together with another agent at this "
                    "budget: nothing to compare.",
                )
            )
            continue
        blocks.append(
            (
                "table",
                Table(
                    ["Comparison", "P(improvement) [95% CI]", "Common tasks"],
                    [
                        [f"{p.reference} > {p.other}", _ci(p.probability, *p.ci), str(p.tasks)]
                        for p in poi
                    ],
                    id=f"improvement{suffix}",
                    numeric={1, 2},
                ),
            )
        )
        names = [f"{p.reference} > {p.other}" for p in poi]
        name = f"improvement{suffix}.png"
        images[name] = _interval_figure(
            out / name,
            names,
            [
                (
                    "Probability of improvement (95% CI)",
                    [p.probability for p in poi],
                    [p.ci for p in poi],
                )
            ],
            [colors.get(p.other, "0.3") for p in poi],
            vline=0.5,
        )
        alt = "Probability of improvement"
        if budget is not None:
            alt += f" at {budget_text(budget)} episodes per waypoint"
        blocks.append(("img", (name, alt)))
    return blocks, images


def _tasks_section(results: Results, prov: Provenance) -> Section:
    """Per task: its budget and a table of every agent's statistics over seeds
    (``id="task-<task>"``)."""
    blocks: list[Block] = [
        ("h2", "Per task"),
        (
            "p",
            "Mean over seeds of each run's evaluation success and return; brackets: 95 % "
            "Student-t interval over seeds (n - 1 degrees of freedom; success intervals "
            f"clipped to [0, 1]; {DASH} with a single seed). Late training success: the mean "
            "success of the last 10 % of training episodes.",
        ),
    ]
    budgets = {b["task"]: b for b in prov.budgets}
    rules = _rules_shown(prov)
    for task in results.tasks:
        b = budgets[task]
        anchors = ", ".join(str(a) for a in b["anchors"]) if b["anchors"] else "workspace"
        blocks.append(("h3", task))
        blocks.append(
            (
                "p",
                f"T = {_text(b['num_waypoints'])} waypoints (anchors: {anchors}), "
                f"{_text(b['steps_per_waypoint'])} low-level steps per waypoint, success bonus "
                f"{_f(b['success_bonus'], 0)}"
                + (f", success counted {SUCCESS_TEXT[b['success']]}" if rules else "")
                + "; training episodes "
                f"{'/'.join(map(str, b['episodes']))}, evaluation episodes "
                f"{'/'.join(map(str, b['eval_episodes']))}.",
            )
        )
        rows = task_table(results, task)
        blocks.append(
            (
                "table",
                Table(
                    [
                        "Agent",
                        "Seeds",
                        "Eval success [95% CI]",
                        "Eval return [95% CI]",
                        "Late training success",
                        "Training low-level steps",
                        "Train s / run",
                    ],
                    [
                        [
                            r.label,
                            f"{len(r.seeds)} ({_seed_list(r.seeds)})",
                            _ci(*r.success),
                            _ci(*r.ret, digits=1),
                            _f(r.train_success_end),
                            f"{r.low_level_steps:,.0f}",
                            _seconds(r.train_s),
                        ]
                        for r in rows
                    ],
                    id=f"task-{_slug(task)}",
                    numeric={2, 3, 4, 5, 6},
                ),
            )
        )
    return blocks, {}


def _strip_file(run: dict[str, Any]) -> Path | None:
    """The strip PNG a run's record points to (relative to its results file's folder)."""
    strip = run.get("strip")
    if not isinstance(strip, dict) or not isinstance(strip.get("path"), str):
        return None
    return Path(run.get("_source") or ".").parent / strip["path"]


def _strips_section(results: Results, out: Path) -> Section:
    """One frame strip per task (``strip-<task>.png``): the greedy plan of the first of
    :data:`STRIP_AGENTS` with a strip (its first label, then its lowest seed), or a line
    saying why there is none."""
    runs = [r for r in results.runs if r["agent"] in STRIP_AGENTS]
    blocks: list[Block] = [("h2", "Frame strips")]
    images: dict[str, bytes] = {}
    if not runs:
        blocks.append(
            (
                "p",
                f"No frame strips: only the waypoint agents ({', '.join(STRIP_AGENTS)}) "
                "leave one, and none of them ran here.",
            )
        )
        return blocks, images
    blocks.append(
        (
            "p",
            "What a trained waypoint agent does: its greedy plan on the run's first evaluation "
            "episode, rendered at the end of the run (`waypoint-rl bench` stores it beside the "
            "results file): the start, each waypoint reached (the waypoint headed for in "
            "yellow, the others in cyan), the end with the episode's return and success. One "
            f"run per task: {' before '.join(STRIP_AGENTS)}, the lowest seed with a strip.",
        )
    )
    labels = {lb: i for i, lb in enumerate(results.labels)}
    found: dict[str, tuple[dict[str, Any], Path] | None] = {}
    reasons: dict[str, str] = {}  # task -> why it has no strip
    for task in results.tasks:
        mine = [r for r in runs if r["task"] == task]
        mine.sort(key=lambda r: (STRIP_AGENTS.index(r["agent"]), labels[r["label"]], r["seed"]))
        paths = ((r, _strip_file(r)) for r in mine)
        found[task] = next(((r, f) for r, f in paths if f is not None and f.is_file()), None)
        if found[task] is None:
            reasons[task] = _no_strip_text(mine)
    if len(reasons) == len(results.tasks) and len(set(reasons.values())) == 1:
        # No task has one, for one reason: say it once.
        why = next(iter(reasons.values())).removeprefix("No frame strip: ")
        blocks.append(("p", f"No task has a frame strip: {why}"))
        return blocks, images
    for task in results.tasks:
        hit = found[task]
        if hit is None:
            blocks.append(("h3", f"{task}: no strip"))
            blocks.append(("p", reasons[task]))
            continue
        r, path = hit
        strip = r["strip"]
        name = f"strip-{_slug(task)}.png"
        data = path.read_bytes()
        (out / name).write_bytes(data)
        images[name] = data
        blocks.append(("h3", f"{task}: {r['label']}, seed {r['seed']}"))
        blocks.append(("img", (name, f"Frame strip of {r['label']} on {task}, seed {r['seed']}")))
        outcome = "success" if strip.get("success") else "no success"
        blocks.append(
            (
                "p",
                f"{r['label']}, seed {r['seed']}: evaluation episode seed "
                f"{_text(strip.get('seed'))}, return {_f(strip.get('return'), 1)}, {outcome}.",
            )
        )
    return blocks, images


def _no_strip_text(runs: Sequence[dict[str, Any]]) -> str:
    """Why a task has no strip, from its waypoint agents' runs."""
    if not runs:
        return f"No frame strip: none of {', '.join(STRIP_AGENTS)} ran on this task."
    for r in runs:
        strip = r.get("strip")
        if isinstance(strip, dict) and isinstance(strip.get("error"), dict):
            err = strip["error"]
            return (
                f"No frame strip: rendering the strip of {r['label']} (seed {r['seed']}) "
                f"failed: {_first_line(err)}"
            )
    for r in runs:
        path = _strip_file(r)
        if path is not None:
            return (
                f"No frame strip: the strip of {r['label']} (seed {r['seed']}), "
                f"{r['strip']['path']} beside its results file, is missing."
            )
    return (
        "No frame strip: the runs were recorded without one (before `waypoint-rl bench` "
        "rendered strips, or with `--no-strips`)."
    )


def _published_section(
    results: Results, prov: Provenance, suites_file: str | Path | None
) -> Section:
    """Every suite's runs beside its published numbers (:func:`_reference_blocks`; no
    blocks for a suite without any)."""
    blocks: list[Block] = []
    for name in prov.suites:
        blocks.extend(_reference_blocks(results, name, suites_file))
    return blocks, {}


def _sample_efficiency_section(
    results: Results, labels: Sequence[str], colors: dict[str, Any], out: Path
) -> Section:
    """Training success curves per task: ``curves_episodes.png`` and ``curves_steps.png``."""
    blocks: list[Block] = [("h2", "Sample efficiency")]
    images: dict[str, bytes] = {}
    curves: dict[str, list[Curve]] = {}
    windows = set()
    for task in results.tasks:
        curves[task] = []
        for label in labels:
            c = training_curve(results, label, task)
            if c is not None:
                curves[task].append(c)
                windows.add(c.window)
    blocks.append(
        (
            "p",
            "Success rate of the training episodes, smoothed by a trailing mean over "
            f"{_window_text(windows)} (10 % of the episodes, at most 50), mean over seeds; "
            "the band is ± one standard error over seeds. Against low-level steps, each "
            "seed's curve is read at a common grid of its cumulative simulator steps.",
        )
    )
    images["curves_episodes.png"] = _curves_figure(
        out / "curves_episodes.png", curves, colors, "episodes"
    )
    blocks.append(("img", ("curves_episodes.png", "Training success vs episodes, per task")))
    images["curves_steps.png"] = _curves_figure(out / "curves_steps.png", curves, colors, "steps")
    blocks.append(("img", ("curves_steps.png", "Training success vs low-level steps, per task")))
    return blocks, images


def _machines_text(prov: Provenance) -> str:
    """The machines the runs ran on, with their number of runs."""
    return "; ".join(f"{m} ({n} runs)" for m, n in prov.machines)


def _wallclock_section(
    results: Results, prov: Provenance, colors: dict[str, Any], out: Path
) -> Section:
    """Time per run of every agent: its table (``id="wallclock"``) and ``wallclock.png``."""
    clock = wallclock(results)
    blocks: list[Block] = [
        ("h2", "Wall-clock"),
        (
            "p",
            "Seconds per run (mean over all of the agent's runs): training, evaluation, and "
            "the whole run including set-up; every run in a worker of its own with one thread "
            f"(engine and BLAS / torch). Machine: {_machines_text(prov)}.",
        ),
        (
            "table",
            Table(
                [
                    "Agent",
                    "Runs",
                    "Train s / run",
                    "Eval s / run",
                    "Wall s / run",
                    "Total hours",
                    "Training steps / s",
                ],
                [
                    [
                        r.label,
                        str(r.runs),
                        _seconds(r.train_s),
                        _seconds(r.eval_s),
                        _seconds(r.wall_s),
                        _f(r.total_h, 2),
                        _f(r.steps_per_s, 0),
                    ]
                    for r in clock
                ],
                id="wallclock",
                numeric={1, 2, 3, 4, 5, 6},
            ),
        ),
    ]
    images = {
        "wallclock.png": _bars_figure(
            out / "wallclock.png",
            [r.label for r in clock],
            [r.train_s for r in clock],
            [colors[r.label] for r in clock],
            "mean training seconds per run",
        )
    }
    blocks.append(("img", ("wallclock.png", "Mean training seconds per run")))
    return blocks, images


def _failures_section(results: Results) -> Section:
    """The runs with an error record and no successful one (``id="failures"``)."""
    blocks: list[Block] = [("h2", "Failed runs")]
    if not results.failures:
        blocks.append(("p", "None."))
        return blocks, {}
    blocks.append(
        (
            "p",
            f"{_plural(len(results.failures), 'run')} with an error record and no "
            "successful one (rerunning the same `waypoint-rl bench` command retries them), "
            "left out of every statistic above.",
        )
    )
    blocks.append(
        (
            "table",
            Table(
                ["Task", "Agent", "Seed", "Stage", "Error"],
                [
                    [
                        f["task"],
                        f["label"],
                        str(f["seed"]),
                        str((f.get("error") or {}).get("stage", "")),
                        _first_line(f.get("error")),
                    ]
                    for f in sorted(
                        results.failures, key=lambda f: (f["task"], f["agent"], f["seed"])
                    )
                ],
                id="failures",
                numeric={2},
            ),
        )
    )
    return blocks, {}


def _provenance_section(results: Results, prov: Provenance, command: str | None) -> Section:
    """How the results were made: commands, code, machines, budgets and seeds
    (``id="budgets"``), versions (``id="versions"``) and every agent's configuration."""
    blocks: list[Block] = [
        ("h2", "How these results were made"),
        ("p", "Sweep command(s), with the number of runs each produced:"),
        ("code", "\n".join(f"{c}    # {n} runs" for c, n in prov.commands)),
    ]
    if command:
        blocks.append(("p", "This report:"))
        blocks.append(("code", command))
    blocks.append(
        (
            "list",
            [
                f"Results files: {', '.join(results.sources)} ({len(results.records)} records, "
                f"{prov.error_lines} of them error records)",
                "Code: " + "; ".join(f"{c} ({n} runs)" for c, n in prov.commits),
                "Backend: " + "; ".join(f"{b} ({n} runs)" for b, n in prov.backends),
                f"Machine: {_machines_text(prov)}",
                f"Runs finished between {prov.finished[0]} and {prov.finished[1]} (UTC)",
            ],
        )
    )
    blocks.append(("h3", "Budgets and seeds"))
    rules = _rules_shown(prov)
    blocks.append(
        (
            "table",
            Table(
                [
                    "Task",
                    "Suite",
                    "T",
                    "Anchors",
                    "Steps / waypoint",
                    "Success bonus",
                    *(["Success counted"] if rules else []),
                    "Training episodes",
                    "Eval episodes (seeds)",
                    "Seeds per agent",
                ],
                [
                    [
                        b["task"],
                        b["suite"],
                        _text(b["num_waypoints"]),
                        ", ".join(str(a) for a in b["anchors"]) if b["anchors"] else "workspace",
                        _text(b["steps_per_waypoint"]),
                        _f(b["success_bonus"], 0),
                        *([SUCCESS_TEXT[b["success"]]] if rules else []),
                        "/".join(map(str, b["episodes"])),
                        "/".join(
                            f"{e} ({s:_}..{s + e - 1:_})"
                            for e in b["eval_episodes"]
                            for s in b["eval_seed"]
                        ),
                        "; ".join(
                            f"{label}: {_seed_list(s)}"
                            for label, s in prov.seeds[b["task"]].items()
                        ),
                    ]
                    for b in prov.budgets
                ],
                id="budgets",
                numeric={2, 4, 5},
            ),
        )
    )
    blocks.append(("h3", "Versions"))
    blocks.append(
        (
            "table",
            Table(
                ["Package", "Version(s)"],
                [[k, ", ".join(v)] for k, v in prov.versions.items()],
                id="versions",
            ),
        )
    )
    blocks.append(("h3", "Agent configurations"))
    blocks.append(
        (
            "p",
            "Every hyperparameter each agent used (its `config`, as its runs recorded it); a "
            "value that differs between tasks is given per task. Overrides given with `--set` "
            "are part of the agent's label where an agent ran with several."
            + (
                " An agent run in several configurations at one budget (overrides, or "
                "resolved settings that differ on one task) is an agent of its own per "
                "configuration, labelled with the settings that tell them apart."
                if results.agent_configs
                else ""
            )
            + (
                " Every label carries its budget (`[K/wp]`: K training episodes per waypoint)."
                if len(results.budget_groups) > 1
                else ""
            ),
        )
    )
    for label in results.labels:
        blocks.append(("p", f"`{label}`:"))
        blocks.append(("code", _format_config(results.of(label))))
    return blocks, {}


def _reference_blocks(
    results: Results, suite_name: str, suites_file: str | Path | None
) -> list[Block]:
    """The section putting a suite's runs beside its published numbers (none without)."""
    from waypoint_rl.bench.suites import get_suite

    try:
        ref = get_suite(suite_name, suites_file).reference
    except (ValueError, OSError):
        return []  # a suite of another suites file: nothing published to compare with
    if ref is None:
        return []
    rows = reference_table(results, ref, suite=suite_name)
    what = "return (summed reward of an episode)" if ref.metric == "return" else "success rate"
    per_step = ref.metric == "return" and ref.horizon is not None
    text = (
        f"Evaluation {what} of {suite_name} beside {ref.source}. Here (the runs of this "
        "report): mean ± standard "
        "error over every evaluation episode of every seed pooled (episodes = seeds x "
        "evaluation episodes), and each seed's mean ± standard error over its own "
        "evaluation episodes, with its evaluation success rate. Every agent the source "
        "lists has a row, run here or not; a difference is here minus the published mean."
    )
    if per_step:
        text += (
            f" The published returns sum {ref.horizon}-step episodes; where an episode here "
            "has another length, compare the return per step (the return divided by the "
            "episode length)."
        )
    digits = 2 if ref.metric == "return" else 3
    headers = ["Task", "Agent", "Seeds", "Episodes", f"Here: {ref.metric} ± s.e."]
    headers += ["Per seed", "Published ± s.e.", "Difference", "Eval success"]
    if per_step:
        headers += ["Steps / episode", "Here / step", "Published / step"]
    table_rows = []
    for r in rows:
        if r.published is None:
            pub, pub_step = DASH, DASH
        else:
            pub = f"{_f(r.published[0], digits)} ± {_f(r.published[1], digits)}"
            pub_step = _f(r.published[0] / ref.horizon, 3) if per_step else DASH
        if r.label is None:  # published, not run here
            here = [r.agent, "not run", DASH, DASH, DASH]
            here_after = [DASH, DASH]
            here_step = [DASH, DASH]
        else:
            here = [
                r.label,
                f"{len(r.seeds)} ({_seed_list(r.seeds)})",
                str(r.n_episodes),
                f"{_f(r.mean, digits)} ± {_f(r.se, digits)}",
                ", ".join(
                    f"{_f(m, digits)} ± {_f(e, digits)} ({_f(100 * w, 0)} %)"
                    for m, e, w in zip(r.seed_means, r.seed_ses, r.seed_successes, strict=True)
                ),
            ]
            here_after = [_f(r.difference, digits), _f(r.success)]
            here_step = [_f(r.steps, 0), _f(r.mean / r.steps, 3) if r.steps else DASH]
        cells = [r.task, *here, pub, *here_after]
        if per_step:
            cells += [*here_step, pub_step]
        table_rows.append(cells)
    numeric = set(range(3, len(headers))) - {5}
    return [
        ("h2", f"Beside the published numbers ({suite_name})"),
        ("p", text),
        ("table", Table(headers, table_rows, id=f"reference-{suite_name}", numeric=numeric)),
    ]


def _slug(text: str) -> str:
    """``push-v3`` -> ``push-v3``; ``push-v3 [anchors=object,goal]`` ->
    ``push-v3-anchors-object-goal`` (an HTML id without spaces)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")


def _window_text(windows: set[int]) -> str:
    if not windows:
        return "episodes"
    ws = sorted(windows)
    return f"{ws[0]} episodes" if len(ws) == 1 else f"{ws[0]}-{ws[-1]} episodes"


def _first_line(err: Any) -> str:
    if not isinstance(err, dict):
        return ""
    msg = f"{err.get('type', 'Error')}: {err.get('message', '')}".strip()
    line = msg.splitlines()[0] if msg else ""
    return line if len(line) <= 240 else line[:239] + "…"


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _format_config(runs: Sequence[dict[str, Any]]) -> str:
    """``key = value`` lines of the agent configs of ``runs``; a key whose value differs
    between runs lists its values per task."""
    import json

    values: dict[str, dict[str, list[str]]] = {}
    for r in runs:
        cfg = (r.get("config") or {}).get("agent") or {}
        for k, v in cfg.items():
            text = json.dumps(v, sort_keys=True)
            per_task = values.setdefault(k, {}).setdefault(r["task"], [])
            if text not in per_task:
                per_task.append(text)
    if not values:
        return "(not recorded)"
    lines = []
    for k in sorted(values):
        distinct = {t for texts in values[k].values() for t in texts}
        if len(distinct) == 1:
            lines.append(f"{k} = {distinct.pop()}")
        else:
            per = "; ".join(f"{task}: {' | '.join(t)}" for task, t in values[k].items())
            lines.append(f"{k} = varies by task ({per})")
    return "\n".join(lines)
