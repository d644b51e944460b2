"""``bevlab plugins``: what resolves for every extension point, and where it comes from."""

from __future__ import annotations

import json

from rich.console import Console
from rich.table import Table

from bevlab.cli.parsing import CommandParser
from bevlab.plugins import DISABLE_ENV, ENTRY_POINT_GROUP, load_plugins, plugins_disabled, resolvable_classes


def build_parser() -> CommandParser:
    """The parser of ``bevlab plugins`` (``--json``)."""
    parser = CommandParser(
        prog="bevlab plugins",
        description=f"List the components of every extension point (built-in and from '{ENTRY_POINT_GROUP}' "
        f"entry points). Set {DISABLE_ENV}=1 to skip third-party plugins.",
    )
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON instead of tables")
    return parser


def main(argv: list[str]) -> int:
    """Run ``bevlab plugins`` on ``argv``: a table per extension point, or JSON; returns the exit code."""
    cfg = build_parser().parse_args(argv)
    table = resolvable_classes()
    plugins = load_plugins()
    if cfg.json:
        print(json.dumps({
            "plugins": [p.__dict__ for p in plugins.values()],
            "components": {k: [i.__dict__ for i in v] for k, v in table.items()},
        }, indent=2))
        return 0
    console = Console()
    for point, infos in table.items():
        t = Table(title=point, title_justify="left", show_lines=False)
        t.add_column("name")
        t.add_column("class_path")
        t.add_column("package")
        for info in infos:
            name = (
                f"{info.name} [yellow](ambiguous: use the class_path)[/yellow]"
                if info.ambiguous
                else info.name
            )
            t.add_row(name, info.class_path, info.origin)
        if not infos:
            t.add_row("[dim](none)[/dim]", "", "")
        console.print(t)
    if plugins_disabled():
        console.print(f"[dim]{DISABLE_ENV} is set: third-party plugins were not loaded.[/dim]")
    elif plugins:
        for p in plugins.values():
            state = f"[red]failed: {p.error}[/red]" if p.error else "[green]loaded[/green]"
            console.print(f"plugin {p.name} ({p.distribution}, {p.module}): {state}")
    else:
        console.print(
            f"[dim]No third-party plugins installed (entry-point group '{ENTRY_POINT_GROUP}').[/dim]"
        )
    return 0
