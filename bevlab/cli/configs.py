"""``bevlab configs``: the shipped config files, by the names that ``--config`` takes.

bevlab's configs and the plugins' overlays: list them, print one, or copy them out to edit (see
:mod:`bevlab.config_files`).
"""

from __future__ import annotations

import shutil
import sys

from jsonargparse import ArgumentParser

from bevlab.config_files import config_dir, copy_configs, find_config, shipped_configs


def build_parser() -> ArgumentParser:
    """The parser of ``bevlab configs`` and its actions (``list``, ``show``, ``copy``)."""
    parser = ArgumentParser(
        prog="bevlab configs",
        description="bevlab's shipped configs and those of the installed plugins. Every --config option "
        "takes their names (bevlab fit --config quickstart --config bevlab_attention_aggregator:attention), "
        "from any folder; a file of that name in the working directory wins.",
    )
    sub = parser.add_subcommands(dest="action", required=False)
    sub.add_subcommand("list", ArgumentParser(), help="list the names, kinds and descriptions (the default)")
    show = ArgumentParser(prog="bevlab configs show")
    show.add_argument("name", help="a config's name, e.g. quickstart or data/warped_world")
    sub.add_subcommand("show", show, help="print a config (and, on stderr, its path)")
    copy = ArgumentParser(prog="bevlab configs copy")
    copy.add_argument(
        "names",
        nargs="*",
        default=[],
        help="the configs to copy (default: all of bevlab's, keeping the layout)",
    )
    copy.add_argument("--to", default="configs", help="the folder to copy into (default: ./configs)")
    copy.add_argument("--overwrite", action="store_true", help="replace files that exist already")
    sub.add_subcommand("copy", copy, help="copy configs into a folder, to edit them")
    return parser


def main(argv: list[str]) -> int:
    """Run ``bevlab configs`` on ``argv`` (the arguments after the command name); returns the exit code."""
    from bevlab.errors import ConfigError

    cfg = build_parser().parse_args(argv)
    action = cfg.get("action") or "list"
    if action == "show":
        path = find_config(cfg.show.name)
        if path is None:
            raise ConfigError(
                f"no shipped config is called {cfg.show.name!r}", hint="'bevlab configs' lists them"
            )
        print(path, file=sys.stderr)
        sys.stdout.write(path.read_text())
        return 0
    if action == "copy":
        written = copy_configs(cfg.copy.to, cfg.copy.names, overwrite=cfg.copy.overwrite)
        print(f"copied {len(written)} config file(s) into {cfg.copy.to}")
        return 0
    configs = shipped_configs()
    width = max((len(c.name) for c in configs), default=4) + 2
    room = max(20, shutil.get_terminal_size((110, 24)).columns - width - 2)  # one line per config
    for kind, title in (
        ("config", "configs (bevlab fit --config NAME; several compose, later ones win)"),
        ("grid", "ablation grids (bevlab ablate --grid NAME)"),
        ("sweeps", "sweep lists (the sweeps of a grid)"),
    ):
        chosen = [c for c in configs if c.kind == kind]
        if chosen:
            print(f"{title}:")
            for c in chosen:
                text = c.description if len(c.description) <= room else c.description[: room - 1] + "…"
                print(f"  {c.name:<{width}}{text}")
            print()
    print(f"bevlab's are in {config_dir()}; 'bevlab configs copy' copies them into ./configs to edit.")
    return 0
