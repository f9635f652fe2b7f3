"""``results.csv`` (one row per run), ``summary.md`` (by sweep point) and ``metrics.png`` of a batch."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

#: Columns before the sweep's and after them; the eval summary's keys follow (docs/batch.md).
HEAD = ["run", "input", "labels"]
TAIL = ["status", "error", "wall_s", "cpu_s", "audio_s", "eval_s", "worker", "seeds", "run_dir", "command"]

#: Plotted against the swept parameter when the runs are scored (the first few present).
HEADLINE = ["detection_rate", "loc_error_median_deg", "false_track_s", "id_switches", "sdri_reverb_db", "stoi",
            "wer"]

_HIGHER_IS_WORSE = ("loc_error", "latency", "false_track", "id_switches", "swaps", "undecided", "wer", "_s")
_LOWER_IS_WORSE = ("detection_rate", "sdr", "sir", "stoi")


def worse_sense(key: str) -> int:
    """+1 when a larger value of ``key`` is worse, -1 when a smaller one is, 0 when neither (counts)."""
    if any(s in key for s in _LOWER_IS_WORSE):
        return -1
    if any(s in key for s in _HIGHER_IS_WORSE):
        return +1
    return 0


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):  # not measured: empty, as eval's null
        return ""
    if isinstance(value, float):
        return repr(value)  # every digit: a cell reads back as the value eval computed
    if isinstance(value, dict):
        return " ".join(f"{k}={v}" for k, v in value.items())
    return str(value)


def flat_row(row: dict[str, Any]) -> dict[str, str]:
    """A worker's row (:func:`flowears.batch.worker.run_one`) as results.csv cells."""
    out = {k: _cell(v) for k, v in row.items() if k not in ("point", "metrics")}
    out.update({k: _cell(v) for k, v in row.get("point", {}).items()})
    out.update({k: _cell(v) for k, v in row.get("metrics", {}).items()})
    return out


def columns(rows: Iterable[dict[str, str]], sweep_keys: list[str]) -> list[str]:
    """The header: fixed columns, sweep keys, then every metric in the order eval gives them."""
    fixed = HEAD + sweep_keys + TAIL
    extra: dict[str, None] = {}
    for row in rows:
        extra.update((k, None) for k in row if k not in fixed)
    return fixed + list(extra)


def write_csv(path: Path, rows: list[dict[str, str]], sweep_keys: list[str]) -> None:
    """Write results.csv through a temporary file and a rename (a reader never sees half of it)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns(rows, sweep_keys), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def read_csv(path: Path) -> dict[str, dict[str, str]]:
    """Rows of an earlier results.csv by run name (empty when there is none)."""
    try:
        with path.open(newline="") as f:
            return {row["run"]: row for row in csv.DictReader(f) if row.get("run")}
    except (OSError, csv.Error, KeyError):
        return {}


def number(text: str | None) -> float | None:
    """A cell as a finite or infinite float; None when empty or not a number."""
    try:
        return float(text) if text not in (None, "") else None
    except ValueError:
        return None


def _stats(rows: list[dict[str, str]], key: str) -> tuple[float | None, float | None, int]:
    """Mean and worst of a column over rows (a run that has no value makes the worst unknown), and the count."""
    values = [number(r.get(key)) for r in rows]
    known = [v for v in values if v is not None and math.isfinite(v)]
    mean = sum(known) / len(known) if known else None
    sense = worse_sense(key)
    if not sense or not values:
        return mean, None, len(known)
    if any(v is not None and not math.isfinite(v) for v in values):
        return mean, math.inf if sense > 0 else -math.inf, len(known)
    if len(known) < len(values):  # never detected: no value, the worst
        return mean, None, len(known)
    return mean, (max(known) if sense > 0 else min(known)), len(known)


def _fmt(value: float | None) -> str:
    if value is None:
        return "—"
    if not math.isfinite(value):
        return "∞" if value > 0 else "−∞"
    return f"{value:.4g}"


def group_by_point(rows: list[dict[str, str]], sweep_keys: list[str]) -> dict[str, list[dict[str, str]]]:
    """Rows by sweep point label (``"loc.count=2, e_t=0.001"``; ``"all runs"`` without a sweep)."""
    groups: dict[str, list[dict[str, str]]] = {}
    for row in rows:
        label = ", ".join(f"{k}={row.get(k, '')}" for k in sweep_keys) or "all runs"
        groups.setdefault(label, []).append(row)
    return groups


def summary_markdown(rows: list[dict[str, str]], sweep_keys: list[str], title: str) -> str:
    """The batch's summary: per sweep point, each metric's mean and worst over its complete runs."""
    metric_keys = [c for c in columns(rows, sweep_keys) if c not in HEAD + sweep_keys + TAIL]
    counts = {s: sum(r.get("status") == s for r in rows) for s in ("complete", "failed", "interrupted")}
    lines = [f"# {title}", "", f"{len(rows)} runs: {counts['complete']} complete, {counts['failed']} failed, "
             f"{counts['interrupted']} interrupted. Mean over the complete runs of a sweep point; worst: the "
             f"largest error or smallest score (— when a run has no value, e.g. a source never detected).", ""]
    for label, group in group_by_point(rows, sweep_keys).items():
        done = [r for r in group if r.get("status") == "complete"]
        lines += [f"## {label}", "", f"{len(done)} of {len(group)} runs complete.", ""]
        if not done:
            continue
        lines += ["| metric | mean | worst | runs |", "| --- | ---: | ---: | ---: |"]
        for key in ["wall_s", "cpu_s", *metric_keys]:
            mean, worst, n = _stats(done, key)
            if n or worst is not None:
                lines.append(f"| {key} | {_fmt(mean)} | {_fmt(worst) if worse_sense(key) else ''} | {n} |")
        lines.append("")
    failed = [r for r in rows if r.get("status") != "complete"]
    if failed:
        lines += ["## Runs not complete", ""]
        lines += [f"- `{r['run']}` ({r.get('status')}): {r.get('error') or 'no error recorded'}" for r in failed]
        lines.append("")
    return "\n".join(lines) + "\n"


def plot_metrics(rows: list[dict[str, str]], sweep: dict[str, list[Any]], path: Path) -> Path | None:
    """Each headline metric (or wall and CPU time, unscored) against the first swept parameter; a line per
    combination of the others, the mean over inputs with their range.  None without a sweep."""
    if not sweep:
        return None
    from flowears.plot.style import new_figure

    done = [r for r in rows if r.get("status") == "complete"]
    present = [k for k in HEADLINE if any(number(r.get(k)) is not None for r in done)]
    keys = present or ["wall_s", "cpu_s"]
    first, others = next(iter(sweep)), list(sweep)[1:]
    xs = sweep[first]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs)
    fig = new_figure(4.0 * len(keys), 3.2)
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, key in zip(axes, keys):
        lines = group_by_point(done, others)
        for label, group in lines.items():
            pts = []
            for i, x in enumerate(xs):
                vals = [v for r in group if r.get(first) == _cell(x)
                        if (v := number(r.get(key))) is not None and math.isfinite(v)]
                if vals:
                    pts.append((x if numeric else i, sum(vals) / len(vals), min(vals), max(vals)))
            if pts:
                px, mean, lo, hi = zip(*pts)
                err = [[m - a for m, a in zip(mean, lo)], [b - m for m, b in zip(mean, hi)]]
                ax.errorbar(px, mean, yerr=err, marker="o", capsize=3, label=label if others else None)
        ax.set_xlabel(first)
        ax.set_ylabel(key)
        if not numeric:
            ax.set_xticks(range(len(xs)), [str(x) for x in xs])
        if others:
            ax.legend(fontsize="small")
    fig.suptitle(f"mean over inputs (bars: range), {len(done)} complete runs")
    fig.savefig(path, dpi=110)
    return path
