"""`--help` that shows each option's default, as every entry point's help should.

argparse's ArgumentDefaultsHelpFormatter prints "(default: None)" for required options and
"(default: False)" for every switch; this one shows a default only where there is one to
show (not None, False, an empty list or string), and never twice (a help text that already
says "default" keeps its own wording).
"""

from __future__ import annotations

import argparse


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends " (default: X)" to an option's help when X is a real default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if ("default" in text or "%(default)" in text or d is None or d is False
                or d == [] or d == "" or d is argparse.SUPPRESS or action.required
                or isinstance(action, argparse._HelpAction)):
            return text
        if isinstance(d, float):
            shown = f"{d:.6g}"
        else:
            shown = "%(default)s"
        return f"{text} (default: {shown})"
