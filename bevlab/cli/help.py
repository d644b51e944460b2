"""The help layout of bevlab's own commands (:class:`~bevlab.cli.parsing.CommandParser` uses it)."""

from __future__ import annotations

from argparse import Action

from jsonargparse import DefaultHelpFormatter


class HelpFormatter(DefaultHelpFormatter):
    """The help of jsonargparse without its ``(default: ...)`` where that misleads.

    Left out after an on/off flag (the default of ``--no-progress`` is its destination's, ``True``, the
    opposite of what the flag says) and after a help text that already states the default in words.
    """

    def _get_help_string(self, action: Action) -> str:
        text = super()._get_help_string(action)
        if action.nargs == 0 or "default" in (action.help or ""):
            text = text.replace(" (default: %(default)s)", "").replace(", default: %(default)s", "")
        return text


__all__ = ["HelpFormatter"]
