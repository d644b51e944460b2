"""Ablation grid files: which runs to train, how to evaluate them, and which table to make.

A grid is a YAML file (see docs/ablation.md)::

    title: Main ablation (paper Tab. 3)
    base: [../base.yaml, ../model/light.yaml]        # config files of every run (relative to this file)
    setup:                                           # bevlab commands run once first (optional)
      - [synth, --out, data/world, --preset, benchmark]
    seeds: [0, 1]
    rows:                                            # each: a name and its overlays ...
      - {name: Img, overlays: [components/img.yaml]}
      - {name: BEV, overlays: [components/bev.yaml, {model: {init_args: {occluded_weight: 1.0}}}]}
    # ... or axes whose product gives the rows (row name: the value names joined by ", ")
    # axes: {components: {Img: [components/img.yaml], BEV: [components/bev.yaml]},
    #        setting: {static: [setting/static.yaml]}}
    test: {data: {init_args: {batch_size: 8}}}       # applied to every evaluation (optional)
    sweeps:                                          # evaluation-time axes (optional; or a file name,
                                                     # or {file: sweeps.yaml, rows: [...]})
      - name: frames
        label: number of frames N
        rows: [Img+BEV+Temp]                         # default: every row
        points: {1: {data: {init_args: {eval_num_frames: 1, eval_ref_index: 0}}}, 2: ...}
      - name: noise
        option: model.init_args.eval_pose_noise_std  # shorthand: one option, x = its value
        values: [0.0, 0.5]                           # (or {x: value})
    table:                                           # columns of results.md: named ones, and any dotted
      columns: [Image, BEV, Temp, Aggregator, model.aggregator.hidden, {Gap: data.eval_gap}]  # saved option
    selection: best                                  # best (on val, which must share no scene with test)
                                                     # or last: the checkpoint that test evaluates
    orderings:                                       # the orderings a paper claims, with verdicts (optional;
      metric: 7-Mean                                 # bevlab.ablation.orderings)
      claims: [{claim: BEV matters, better: BEV, worse: Img}]

An overlay is a config file (a path) or an inline config fragment (a mapping, nested like a config file).
Sweeps change only the options of ``bevlab test`` on a trained run: nothing is retrained per point.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bevlab.ablation.orderings import Claim, OrderingError, parse_claims, split_side
from bevlab.config_files import find_config

Overlay = Path | dict
"""A config file or an inline config fragment."""

COMPONENTS = ("Image", "BEV", "Temp", "Post", "Backbone", "BEV loss")
"""The component columns of results.md when a grid names none."""

NAMED_COLUMNS = (*COMPONENTS, "Aggregator", "Image branch", "Decoder")
"""Columns results.md knows by name (read from each run's saved config, :func:`bevlab.ablation.report.
components`); any other column is an option of the saved config (``table: {columns: [...]}``)."""

_GRID_KEYS = {
    "title", "base", "setup", "seeds", "rows", "axes", "test", "sweeps", "table", "selection", "orderings"
}  # fmt: skip
SELECTIONS = ("best", "last")
"""How a run's tested checkpoint is chosen: ModelCheckpoint's best on the val stage, or the last one."""
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9+_.,= ()-]*$")


class GridError(ValueError):
    """A grid file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Row:
    """One row of the table: its name and the overlays on top of the grid's base configs."""

    name: str
    overlays: tuple[Overlay, ...]

    @property
    def slug(self) -> str:
        """The row's folder name."""
        return slug(self.name)


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its value on the sweep's axis and the options that test it."""

    x: float
    """The point's value on the axis (the x of sweeps.png)."""
    config: dict
    """The fragment given to ``bevlab test`` (on top of the run's saved config)."""

    @property
    def slug(self) -> str:
        """The point's folder name (its value, e.g. ``0.5``)."""
        return slug(f"{self.x:g}")


@dataclass(frozen=True)
class Sweep:
    """An evaluation-time axis: the same trained runs tested at several points."""

    name: str
    label: str
    points: tuple[SweepPoint, ...]
    rows: tuple[str, ...] | None = None
    """Names of the rows it applies to (None: all)."""

    def applies_to(self, row: Row) -> bool:
        """Whether the runs of ``row`` are tested at this sweep's points."""
        return self.rows is None or row.name in self.rows


@dataclass(frozen=True)
class Grid:
    """An ablation grid file (:func:`load_grid`): its rows, seeds, setup, test options, sweeps and table."""

    path: Path
    """The grid file (relative paths in it are relative to its folder)."""
    title: str
    base: tuple[Path, ...]
    """The config files every run starts from, in order."""
    rows: tuple[Row, ...]
    seeds: tuple[int, ...] = (0,)
    setup: tuple[tuple[str, ...], ...] = ()
    """bevlab commands run once before any run: argument lists after ``bevlab`` (``[synth, --out, D]``)."""
    test: dict = field(default_factory=dict)
    """A config fragment applied to every evaluation (on top of the run's saved config)."""
    sweeps: tuple[Sweep, ...] = ()
    columns: tuple[str, ...] = COMPONENTS
    """The headers of results.md's component columns, in order."""
    column_options: dict[str, str] = field(default_factory=dict)
    """The columns that show an option of each run's saved config: header -> dotted option."""
    selection: str = "best"
    """``best`` (on val: the val and test stages must share no scene) or ``last``."""
    orderings: tuple[Claim, ...] = ()
    """The orderings the grid's paper claims (:mod:`bevlab.ablation.orderings`)."""

    def row(self, name: str) -> Row:
        """The row called ``name``; a :class:`GridError` naming the rows when there is none."""
        for r in self.rows:
            if r.name == name:
                return r
        raise GridError(f"grid {self.path}: no row {name!r}; rows are {[r.name for r in self.rows]}")


def slug(name: str) -> str:
    """A folder name for a row or point name (``Img+BEV+Temp (ResNet)`` -> ``img+bev+temp_resnet``)."""
    s = re.sub(r"[^a-z0-9+.=-]+", "_", name.lower()).strip("_")
    return s or "_"


def dotted(option: str, value: Any) -> dict:
    """``"a.b.c", v`` -> ``{"a": {"b": {"c": v}}}``."""
    keys = option.split(".")
    if not all(keys):
        raise ValueError(f"option {option!r}: expected dotted keys such as model.init_args.thresholds")
    out: Any = value
    for key in reversed(keys):
        out = {key: out}
    return out


def load_grid(path: str | Path) -> Grid:
    """Read and check a grid file (relative paths in it are relative to the file's folder)."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise GridError(f"grid {path}: unreadable ({err})") from err
    if not isinstance(raw, dict):
        raise GridError(f"grid {path}: expected a mapping with base and rows (or axes)")
    unknown = sorted(set(raw) - _GRID_KEYS)
    if unknown:
        raise GridError(f"grid {path}: unknown fields {unknown}; fields are {sorted(_GRID_KEYS)}")
    ctx = _Context(path)
    base = tuple(ctx.file(p, "base") for p in ctx.list(raw.get("base", []), "base"))
    if "rows" in raw and "axes" in raw:
        raise GridError(f"grid {path}: give rows or axes, not both")
    if "rows" in raw:
        rows = tuple(ctx.row(r, i) for i, r in enumerate(ctx.list(raw["rows"], "rows")))
    elif "axes" in raw:
        rows = ctx.axes(raw["axes"])
    else:
        raise GridError(f"grid {path}: no rows (give rows or axes)")
    if not rows:
        raise GridError(f"grid {path}: rows is empty")
    names = [r.name for r in rows]
    for name in names:
        if names.count(name) > 1 or [slug(n) for n in names].count(slug(name)) > 1:
            raise GridError(f"grid {path}: row name {name!r} is not unique (folder {slug(name)!r})")
    seeds = ctx.list(raw.get("seeds", [0]), "seeds")
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise GridError(f"grid {path}: seeds must be a list of integers, got {seeds!r}")
    setup = []
    for i, command in enumerate(ctx.list(raw.get("setup", []), "setup")):
        if not (
            isinstance(command, list) and command and all(isinstance(a, (str, int, float)) for a in command)
        ):
            raise GridError(
                f"grid {path}: setup[{i}] must be a bevlab command as a list, e.g. [synth, --out, DIR]"
            )
        setup.append(tuple(str(a) for a in command))
    test = raw.get("test") or {}
    if not isinstance(test, dict):
        raise GridError(f"grid {path}: test must be a config fragment (a mapping)")
    sweeps = ctx.sweeps(raw.get("sweeps") or [], names)
    sweep_names = [s.name for s in sweeps]
    if len(set(map(slug, sweep_names))) != len(sweep_names):
        raise GridError(f"grid {path}: sweep names {sweep_names} are not unique")
    columns, column_options = ctx.columns(raw.get("table") or {})
    selection = raw.get("selection", "best")
    if selection not in SELECTIONS:
        raise GridError(f"grid {path}: selection must be one of {list(SELECTIONS)}, got {selection!r}")
    try:
        orderings = parse_claims(raw.get("orderings"), f"grid {path}")
        for claim in orderings:
            for side in (claim.better, *claim.worse):
                row, sweep, _ = split_side(side)
                if row not in names:
                    raise OrderingError(f"grid {path}: ordering {claim.claim!r}: no row {row!r}")
                if sweep is not None and sweep not in sweep_names:
                    raise OrderingError(f"grid {path}: ordering {claim.claim!r}: no sweep {sweep!r}")
    except OrderingError as err:
        raise GridError(str(err)) from err
    return Grid(
        path=path,
        title=str(raw.get("title") or path.stem),
        base=base,
        rows=rows,
        seeds=tuple(seeds),
        setup=tuple(setup),
        test=test,
        sweeps=sweeps,
        columns=columns,
        column_options=column_options,
        selection=selection,
        orderings=orderings,
    )


class _Context:
    """Parsing helpers that name the grid file and the field in their errors."""

    def __init__(self, path: Path, where: str | None = None):
        self.path, self.where = path, where or f"grid {path}"

    def error(self, message: str) -> GridError:
        return GridError(f"{self.where}: {message}")

    def list(self, value: Any, name: str) -> list:
        if not isinstance(value, list):
            raise self.error(f"{name} must be a list, got {type(value).__name__}")
        return value

    def file(self, value: Any, name: str) -> Path:
        if not isinstance(value, str):
            raise self.error(f"{name}: expected a file name, got {value!r}")
        p = Path(value)
        p = p if p.is_absolute() else (self.path.parent / p)
        if not p.is_file():
            p = find_config(value) or p  # a shipped config by name: quickstart, PACKAGE:NAME
        if not p.is_file():
            raise self.error(f"{name}: {value} does not exist (looked for {p}, and for a shipped config)")
        return p.resolve()

    def overlays(self, value: Any, name: str) -> tuple[Overlay, ...]:
        out: list[Overlay] = []
        for i, item in enumerate(self.list(value, name)):
            if isinstance(item, dict):
                out.append(item)
            else:
                out.append(self.file(item, f"{name}[{i}]"))
        return tuple(out)

    def row(self, value: Any, i: int) -> Row:
        if not isinstance(value, dict) or "name" not in value or set(value) - {"name", "overlays"}:
            raise self.error(f"rows[{i}] must be {{name: ..., overlays: [...]}}, got {value!r}")
        name = str(value["name"])
        if not _NAME.match(name):
            raise self.error(f"rows[{i}]: name {name!r} may use letters, digits, spaces and + _ . , = ( ) -")
        return Row(name, self.overlays(value.get("overlays", []), f"rows[{i}].overlays"))

    def axes(self, value: Any) -> tuple[Row, ...]:
        if not isinstance(value, dict) or not value:
            raise self.error("axes must map axis names to {value name: overlays}")
        choices = []
        for axis, options in value.items():
            if not isinstance(options, dict) or not options:
                raise self.error(f"axes.{axis} must map value names to lists of overlays")
            choices.append([(str(n), self.overlays(o, f"axes.{axis}.{n}")) for n, o in options.items()])
        rows = []
        for combo in itertools.product(*choices):
            rows.append(Row(", ".join(n for n, _ in combo), tuple(o for _, ovs in combo for o in ovs)))
        return tuple(rows)

    def columns(self, table: Any) -> tuple[tuple[str, ...], dict[str, str]]:
        """The columns of ``table: {columns: [...]}``: their headers and the option each option column shows.

        A column is a named one (:data:`NAMED_COLUMNS`), a dotted option of the runs' saved config
        (``model.init_args.aggregator``; ``init_args`` may be left out) shown under its own name, or
        ``{header: option}``.
        """
        if not isinstance(table, dict) or set(table) - {"columns"}:
            raise self.error(f"table must be {{columns: [...]}}, got {table!r}")
        headers: list[str] = []
        options: dict[str, str] = {}
        for i, item in enumerate(self.list(table.get("columns", list(COMPONENTS)), "table.columns")):
            if isinstance(item, str) and item in NAMED_COLUMNS:
                header, option = item, None
            elif isinstance(item, str) and "." in item:
                header, option = item, item
            elif isinstance(item, dict) and len(item) == 1 and all(isinstance(v, str) for v in item.values()):
                header, option = next(iter(item.items()))
            else:
                raise self.error(
                    f"table.columns[{i}]: {item!r} is neither a named column ({', '.join(NAMED_COLUMNS)}), "
                    "a dotted option of the runs' config (model.init_args.aggregator) nor {header: option}"
                )
            header = str(header)
            if option is not None:
                try:
                    dotted(option, None)
                except ValueError as err:
                    raise self.error(f"table.columns[{i}]: {err}") from err
                options[header] = option
            if header in headers:
                raise self.error(f"table.columns: the header {header!r} appears twice")
            headers.append(header)
        return tuple(headers), options

    def sweeps(self, value: Any, row_names: Sequence[str]) -> tuple[Sweep, ...]:
        """A list of sweeps, a sweeps file, or ``{file: ..., rows: [...]}`` (the rows they apply to)."""
        rows = None
        if isinstance(value, dict):
            if set(value) - {"file", "rows"} or "file" not in value:
                raise self.error("sweeps: expected a list, a file name, or {file: ..., rows: [...]}")
            rows = value.get("rows")
            value = value["file"]
        ctx = self
        if isinstance(value, str):
            sweeps_path = self.file(value, "sweeps")
            try:
                value = yaml.safe_load(sweeps_path.read_text()) or []
            except yaml.YAMLError as err:
                raise self.error(f"sweeps file {sweeps_path}: unreadable ({err})") from err
            ctx = _Context(self.path, f"grid {self.path}, sweeps file {sweeps_path}")
        out = []
        for i, item in enumerate(ctx.list(value, "sweeps")):
            if rows is not None and isinstance(item, dict):
                item = {**item, "rows": rows}
            out.append(ctx.sweep(item, i, row_names))
        return tuple(out)

    def sweep(self, value: Any, i: int, row_names: Sequence[str]) -> Sweep:
        where = f"sweeps[{i}]"
        allowed = {"name", "label", "rows", "points", "option", "values"}
        if not isinstance(value, dict) or "name" not in value or set(value) - allowed:
            raise self.error(
                f"{where} must have name and points (or option and values); fields {sorted(allowed)}"
            )
        name = str(value["name"])
        rows = value.get("rows")
        if rows is not None:
            missing = [r for r in self.list(rows, f"{where}.rows") if r not in row_names]
            if missing:
                raise self.error(f"{where}.rows: no rows {missing}; rows are {list(row_names)}")
            rows = tuple(str(r) for r in rows)
        if ("points" in value) == ("option" in value):
            raise self.error(f"{where}: give points, or option with values")
        if "points" in value:
            raw_points = value["points"]
            if not isinstance(raw_points, Mapping) or not raw_points:
                raise self.error(f"{where}.points must map x values to config fragments")
            items = list(raw_points.items())
        else:
            option, values = str(value["option"]), value.get("values")
            if isinstance(values, Mapping):
                pairs = list(values.items())
            elif isinstance(values, list) and values:
                pairs = [(v, v) for v in values]
            else:
                raise self.error(f"{where}.values must be a list or an {{x: value}} mapping")
            try:
                items = [(x, dotted(option, v)) for x, v in pairs]
            except ValueError as err:
                raise self.error(f"{where}.option: {err}") from err
        points = []
        for x, fragment in items:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self.error(f"{where}: x values must be numbers, got {x!r}")
            if not isinstance(fragment, dict):
                raise self.error(f"{where}: the point {x} must be a config fragment (a mapping)")
            points.append(SweepPoint(float(x), fragment))
        if len({p.slug for p in points}) != len(points):
            raise self.error(f"{where}: x values repeat")
        return Sweep(name, str(value.get("label") or name), tuple(points), rows)
