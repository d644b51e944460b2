"""The grid's results: CSV files per run and sweep point, the paper's tables, the orderings and a plot.

``results.csv`` (one row per run), ``sweeps.csv`` (one row per run and sweep point), ``results.md`` (tables
laid out like the paper's, and the verdicts of the claimed orderings), ``orderings.csv`` and ``sweeps.png``
(IoU against each sweep axis).

What ran is read from each run's SAVED config (``config.yaml`` written by ``bevlab fit``), never from the grid
file; the numbers are the ``results.json`` files ``bevlab test --results`` wrote (the task's IoU metrics).
"""

from __future__ import annotations

import csv
import importlib
import math
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from bevlab.ablation.grid import Grid
from bevlab.ablation.orderings import evaluate, orderings_records, orderings_table
from bevlab.ablation.plan import MAIN_EVAL, Run, read_status
from bevlab.ablation.selection import describe_selection, read_selection
from bevlab.metrics import MEAN_GROUPS, read_results

SHORT_NAMES = {
    "drivable_area": "drivable",
    "ped_crossing": "crossing",
    "walkway": "walkway",
    "carpark": "carpark",
    "road_segment": "road segment",
    "lane": "lane",
    "occlusion": "occlusion",
    "car": "car",
    "truck": "truck",
    "bus": "bus",
    "trailer": "trailer",
    "construction_vehicle": "cons. veh.",
    "pedestrian": "pedestrian",
    "motorcycle": "motorcycle",
    "bicycle": "bicycle",
    "traffic_cone": "traffic cone",
    "barrier": "barrier",
}
"""Column headers of results.md (the paper's)."""

SETTING_TITLES = {
    "visible": "visible setting (occluded cells excluded; the paper's standard)",
    "fov": 'FOV setting (every cell in the field of view; the paper\'s "(F)")',
}


# what ran
def _class(spec: Any) -> str | None:
    if isinstance(spec, dict):
        return spec.get("class_path")
    return spec if isinstance(spec, str) else None


def _reference_only(class_path: str) -> bool:
    """Whether an aggregator class encodes the reference frame only (its ``reference_only`` flag)."""
    module, _, name = class_path.rpartition(".")
    try:
        return bool(getattr(getattr(importlib.import_module(module), name), "reference_only", False))
    except (ImportError, AttributeError, ValueError):
        return name == "ReferenceOnly"


def backbone_label(spec: Any) -> str:
    """``resnet18 (2 stages)``, ``DeepLabV3+ ResNet-50``, or the class name of another backbone."""
    class_path = _class(spec) or "bevlab.models.ResNetBackbone"
    args = (spec.get("init_args") if isinstance(spec, dict) else None) or {}
    name = class_path.rpartition(".")[2]
    if name == "ResNetBackbone":
        stages = args.get("stages", 2)
        return f"{args.get('name', 'resnet18')}" + ("" if stages == 4 else f" ({stages} stages)")
    if name == "DeepLabV3PlusResNet50":
        return "DeepLabV3+ ResNet-50"
    return name


def _short(model: dict, option: str, default: str) -> str:
    """The class name of a component option of the model (``none`` when None, ``default`` when not set)."""
    if option in model and model[option] is None:
        return "none"
    return (_class(model.get(option)) or default).rpartition(".")[2]


def option_value(config: dict, option: str) -> Any:
    """The value of a dotted ``option`` of a saved config; None when the config does not have it.

    ``init_args`` may be left out of ``option`` (``model.aggregator.hidden``); a component's value is its
    class name.
    """
    node: Any = config
    for key in option.split("."):
        if isinstance(node, dict) and key not in node and isinstance(node.get("init_args"), dict):
            node = node["init_args"]
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if isinstance(node, dict) and "class_path" in node:
        return _class(node).rpartition(".")[2]
    return node


COLUMN_KEYS = {"Aggregator": "aggregator", "Image branch": "image_branch", "Decoder": "decoder"}
"""The record key of each named column of results.md whose key differs from its header."""


def components(config: dict) -> dict[str, Any]:
    """The components of a run, read from its saved ``config.yaml`` (as a dict), by column header.

    Those are Image, BEV, Temp, Post (bools), Backbone (label), BEV loss (whether a BEV-space loss trains the
    network: not in the paper's Img rows), the class names of the aggregator, image branch and decoder, and
    the settings a reader of the table needs.
    """
    model = (config.get("model") or {}).get("init_args") or {}
    data = (config.get("data") or {}).get("init_args") or {}
    aggregator = _class(model.get("aggregator")) or "bevlab.models.MaskedMax"
    image = model.get("image_branch", "default") is not None
    bev = model.get("bev_decoder", "default") is not None
    return {
        "Image": image,
        "BEV": bev,
        "BEV loss": bev or bool(model.get("supervise_warped_image", False)),
        "Temp": not _reference_only(aggregator),
        "Post": bool(model.get("post_mean", False)),
        "Backbone": backbone_label(model.get("backbone")),
        "aggregator": aggregator.rpartition(".")[2],
        "image_branch": _short(model, "image_branch", "StaticObjectImageBranch"),
        "decoder": _short(model, "bev_decoder", "ResidualBEVDecoder"),
        "classes": data.get("classes"),
        "image_size": "x".join(str(v) for v in data.get("image_size") or []),
        "train_frames": data.get("train_num_frames"),
        "eval_frames": data.get("eval_num_frames"),
        "eval_gap": "-".join(str(v) for v in data.get("eval_gap") or []),
        "max_epochs": (config.get("trainer") or {}).get("max_epochs"),
    }


# records
def _metric_columns(results: dict) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for setting, prefix in (("visible", ""), ("fov", "fov/")):
        values = results["settings"].get(setting)
        if values is None:
            continue
        for name, v in values["iou"].items():
            out[f"{prefix}iou/{name}"] = v
        for name, v in values["means"].items():
            out[f"{prefix}{name}"] = v
    return out


def collect(runs: Sequence[Run], options: Mapping[str, str] | None = None) -> tuple[list[dict], list[dict]]:
    """``(records, sweep_records)``: one record per run (main test) and one per run and sweep point.

    ``options`` (header -> dotted option, a grid's option columns) adds those values of each run's saved
    config to its record.
    """
    records, sweep_records = [], []
    for run in runs:
        status = read_status(run)
        fit = status.get("fit") or {}
        base: dict[str, Any] = {"row": run.row.name, "seed": run.seed}
        config = {}
        if run.saved_config.is_file():
            config = yaml.safe_load(run.saved_config.read_text()) or {}
            base.update(components(config))
            base.update({header: option_value(config, option) for header, option in (options or {}).items()})
        evals = status.get("evaluations") or {}
        main = evals.get(MAIN_EVAL) or {}
        record = {**base, "status": "not run", "error": status.get("error") or fit.get("error")}
        if fit.get("status") == "failed":
            record["status"] = "failed (fit)"
        elif fit.get("status") == "running":
            record["status"] = "unfinished"
        elif main.get("status") == "failed":
            record.update(status="failed (test)", error=main.get("error"))
        elif main.get("status") == "done":
            results = read_results(main["results"])
            record.update(status="done", split=results["split"], samples=results["samples"])
            record["selected_on"] = describe_selection(read_selection(run.dir)) or fit.get("selection")
            record.update(_metric_columns(results))
        record.update(
            fit_seconds=fit.get("seconds"),
            test_seconds=main.get("seconds"),
            checkpoint=fit.get("checkpoint"),
            config=str(run.saved_config) if config else None,
            folder=str(run.dir),
        )
        records.append(record)
        for evaluation in run.evaluations[1:]:
            ev = evals.get(evaluation.name) or {}
            rec = {"row": run.row.name, "seed": run.seed, "sweep": evaluation.sweep, "x": evaluation.x}
            rec.update(status=ev.get("status", "not run"), error=ev.get("error"), seconds=ev.get("seconds"))
            if ev.get("status") == "done":
                results = read_results(ev["results"])
                rec["samples"] = results["samples"]
                rec.update(_metric_columns(results))
            sweep_records.append(rec)
    return records, sweep_records


def write_csv(path: Path, records: Sequence[dict]) -> Path:
    """A CSV with the union of the records' keys (first-seen order); IoU values are fractions in [0, 1]."""
    columns: list[str] = []
    for r in records:
        columns += [k for k in r if k not in columns]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for r in records:
            writer.writerow({k: _csv_value(r.get(k)) for k in columns})
    return path


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


# tables
def mean_columns(records: Sequence[dict]) -> list[str]:
    """The columns of the paper's means for the records' class setting.

    4-Mean and 7-Mean (static), the dataset's class mean for static+object (``14-Mean`` on nuScenes,
    ``Argoverse-8-Mean``), else the mean over the classes.
    """
    keys = {k for r in records for k in r}
    if "7-Mean" in keys:
        return ["4-Mean", "7-Mean"]
    groups = [g for g in MEAN_GROUPS if g in keys and g != "4-Mean"]
    return groups or ["mean"]


def primary_metric(records: Sequence[dict]) -> str:
    """The mean that the sweeps' plot and tables show: the last of :func:`mean_columns`."""
    return mean_columns(records)[-1]


def _stats(values: Sequence[float | None]) -> tuple[float, float | None, int] | None:
    present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not present:
        return None
    std = statistics.stdev(present) if len(present) > 1 else None
    return statistics.fmean(present), std, len(present)


def _fmt(stats: tuple[float, float | None, int] | None, bold: bool = False) -> str:
    if stats is None:
        return "n/a"
    mean, std, _ = stats
    text = f"{100 * mean:.1f}" + (f" ± {100 * std:.1f}" if std is not None else "")
    return f"**{text}**" if bold else text


def _class_names(records: Sequence[dict]) -> list[str]:
    names: list[str] = []
    for r in records:
        names += [k[4:] for k in r if k.startswith("iou/") and k[4:] not in names]
    return names


def component_table(
    records: Sequence[dict], rows: Sequence[str], columns: Sequence[str], setting: str
) -> str:
    """A markdown table of IoU [%] per grid row; the best value of every column in bold.

    One line per grid row (mean ± std over its seeds): the component columns, per-class IoU and the means.

    Args:
        records: the runs' records (:func:`collect`).
        rows: the grid's row names, in order.
        columns: the component columns' headers.
        setting: ``visible`` or ``fov`` (the ``fov/`` metrics).
    """
    prefix = "" if setting == "visible" else "fov/"
    classes = _class_names(records)
    metrics = [f"{prefix}iou/{c}" for c in classes] + [f"{prefix}{m}" for m in mean_columns(records)]
    done = [r for r in records if r.get("status") == "done"]
    by_row = {name: [r for r in done if r["row"] == name] for name in rows}
    stats = {name: {m: _stats([r.get(m) for r in rs]) for m in metrics} for name, rs in by_row.items()}
    best = {}
    for m in metrics:
        values = [s[m][0] for s in stats.values() if s[m] is not None]
        best[m] = max(values) if values else None
    headers = ["row", *columns, *(SHORT_NAMES.get(c, c) for c in classes)]
    headers += ["Mean" if m == "14-Mean" else m for m in mean_columns(records)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join([":--", *[":-:"] * (len(headers) - 1)]) + "|"]
    seeds = max((len({r["seed"] for r in records if r["row"] == n}) for n in rows), default=0)
    for name in rows:
        rs = by_row[name]
        label = name if len(rs) == seeds else f"{name} ({len(rs)} of {seeds} seeds)"
        first = rs[0] if rs else next((r for r in records if r["row"] == name), {})
        cells = [label]
        for c in columns:
            cells.append(_cell(first.get(COLUMN_KEYS.get(c, c))))
        for m in metrics:
            s = stats[name][m]
            cells.append(
                _fmt(s, bold=s is not None and best[m] is not None and len(rows) > 1 and s[0] == best[m])
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(value: Any) -> str:
    """A component cell: ✓ for true, empty for false and missing, numbers in short form."""
    if isinstance(value, bool):
        return "✓" if value else ""
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def sweep_table(sweep_records: Sequence[dict], sweep: str, metric: str) -> str:
    """A markdown table of one sweep: ``metric`` (mean ± std over seeds) per row and point.

    Args:
        sweep_records: the records of every run and sweep point (:func:`collect`).
        sweep: the sweep's name.
        metric: the record key shown, e.g. ``7-Mean``.
    """
    recs = [r for r in sweep_records if r["sweep"] == sweep]
    xs = sorted({r["x"] for r in recs})
    rows = list(dict.fromkeys(r["row"] for r in recs))
    lines = [
        "| row | " + " | ".join(f"{x:g}" for x in xs) + " |",
        "|:--|" + "|".join([":-:"] * len(xs)) + "|",
    ]
    for name in rows:
        cells = []
        for x in xs:
            values = [
                r.get(metric) for r in recs if r["row"] == name and r["x"] == x and r["status"] == "done"
            ]
            cells.append(_fmt(_stats(values)))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_sweeps(path: Path, grid: Grid, sweep_records: Sequence[dict], metric: str) -> Path | None:
    """Plot one panel per sweep: ``metric`` (percent) against the sweep's x, a line per row.

    Error bars are the std over seeds (the paper's Fig. "ablation"). Returns ``path``, or None when no sweep
    point finished.

    Args:
        path: the PNG file.
        grid: the grid (its sweeps' labels).
        sweep_records: the records of every run and sweep point (:func:`collect`).
        metric: the record key plotted, e.g. ``7-Mean``.
    """
    sweeps = [
        s for s in grid.sweeps if any(r["sweep"] == s.name and r["status"] == "done" for r in sweep_records)
    ]
    if not sweeps:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sweeps), figsize=(4.2 * len(sweeps), 3.4), squeeze=False)
    for ax, sweep in zip(axes[0], sweeps, strict=True):
        recs = [r for r in sweep_records if r["sweep"] == sweep.name and r["status"] == "done"]
        for name in dict.fromkeys(r["row"] for r in recs):
            xs, ys, es = [], [], []
            for x in sorted({r["x"] for r in recs if r["row"] == name}):
                s = _stats([r.get(metric) for r in recs if r["row"] == name and r["x"] == x])
                if s is not None:
                    xs.append(x), ys.append(100 * s[0]), es.append(100 * (s[1] or 0.0))
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=name)
        ax.set_xlabel(sweep.label)
        ax.set_ylabel(f"{metric} IoU [%]")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_markdown(
    path: Path,
    grid: Grid,
    records: Sequence[dict],
    sweep_records: Sequence[dict],
    command: str,
    plot: Path | None,
) -> Path:
    """Write results.md: the tables of the paper's layout, the sweeps, the orderings and the failures.

    Args:
        path: the file.
        grid: the grid (title, columns, sweeps, orderings).
        records: the runs' records (:func:`collect`).
        sweep_records: the records of every run and sweep point.
        command: the command that made the grid (shown at the top).
        plot: the sweeps' PNG to link, or None.

    Returns:
        ``path``.
    """
    rows = list(dict.fromkeys(r["row"] for r in records))
    done = [r for r in records if r.get("status") == "done"]
    seeds = sorted({r["seed"] for r in records})
    lines = [f"# {grid.title}", "", "Made by `bevlab ablate` with:", "", "```bash", command, "```", ""]
    if done:
        splits = sorted({str(r.get("split", "?")) for r in done})
        samples = sorted({r.get("samples") for r in done})
        selections = sorted({str(r.get("selected_on") or "?") for r in done})
        lines += [
            f"IoU [%] on `{'`, `'.join(splits)}` ({', '.join(map(str, samples))} clips), mean ± sample std "
            f"over seeds {', '.join(map(str, seeds))}; best value per column in bold. Checkpoints: "
            f"{'; '.join(selections)}. Components are read from each run's saved config.yaml. Per-run "
            "numbers: results.csv.",
            "",
        ]
    for setting in ("visible", "fov"):
        if setting == "fov" and not any(k.startswith("fov/") for r in done for k in r):
            continue
        title = SETTING_TITLES[setting]
        lines += [f"## {title[0].upper()}{title[1:]}", ""]
        lines += [component_table(records, rows, grid.columns, setting), ""]
    metric = primary_metric(done or records)
    sweep_names = [s for s in grid.sweeps if any(r["sweep"] == s.name for r in sweep_records)]
    if sweep_names:
        lines += ["## Sweeps (evaluation-time axes of the trained runs)", ""]
        lines += [
            f"{metric} IoU [%], visible setting, mean ± std over seeds (sweeps.csv has every class).",
            "",
        ]
        for sweep in sweep_names:
            lines += [
                f"### {sweep.name}: {sweep.label}",
                "",
                sweep_table(sweep_records, sweep.name, metric),
                "",
            ]
        if plot is not None:
            lines += [f"![sweeps]({plot.name})", ""]
    if grid.orderings:
        lines += [
            "## Orderings the paper claims",
            "",
            "Paired differences over the seeds both sides share (points of IoU, mean ± sample std); "
            "verdict: holds / reversed when the 95 % confidence interval of the mean difference (Student's "
            "t) excludes 0, else not resolved (docs/ablation.md, Orderings). orderings.csv has every "
            "seed's difference.",
            "",
            orderings_table(evaluate(grid.orderings, records, sweep_records)),
            "",
        ]
    lines += [
        "## Runs",
        "",
        "| row | seed | status | fit [min] | test [min] | folder |",
        "|:--|:-:|:--|--:|--:|:--|",
    ]
    for r in records:
        fit = f"{r['fit_seconds'] / 60:.1f}" if r.get("fit_seconds") else ""
        test = f"{r['test_seconds'] / 60:.1f}" if r.get("test_seconds") else ""
        folder = Path(r["folder"])
        lines.append(
            f"| {r['row']} | {r['seed']} | {r['status']} | {fit} | {test} "
            f"| `{folder.parent.name}/{folder.name}` |"
        )
    failed = [r for r in records if r.get("error")] + [r for r in sweep_records if r.get("error")]
    if failed:
        lines += ["", "Errors:", ""]
        for r in failed:
            where = f"{r['row']} / seed {r['seed']}" + (
                f" / {r['sweep']}={r['x']:g}" if r.get("sweep") else ""
            )
            lines.append(f"- {where}: {r['error']}")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_report(out: Path, grid: Grid, runs: Sequence[Run], command: str) -> dict[str, Path]:
    """Collect every run and write the grid's result files into ``out``; returns them by file name.

    The files are results.csv, sweeps.csv and sweeps.png (when the grid has sweeps), orderings.csv (when it
    claims orderings) and results.md.

    Args:
        out: the grid's output folder.
        grid: the grid.
        runs: its runs.
        command: the command that made the grid (shown in results.md).
    """
    records, sweep_records = collect(runs, grid.column_options)
    files = {"results.csv": write_csv(out / "results.csv", records)}
    plot = None
    if sweep_records:
        files["sweeps.csv"] = write_csv(out / "sweeps.csv", sweep_records)
        done = [r for r in records if r.get("status") == "done"]
        plot = plot_sweeps(out / "sweeps.png", grid, sweep_records, primary_metric(done or sweep_records))
        if plot is not None:
            files["sweeps.png"] = plot
    if grid.orderings:
        rows = orderings_records(evaluate(grid.orderings, records, sweep_records))
        files["orderings.csv"] = write_csv(out / "orderings.csv", rows)
    files["results.md"] = write_markdown(out / "results.md", grid, records, sweep_records, command, plot)
    return files
