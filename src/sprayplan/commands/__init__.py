"""Subcommands of the ``sprayplan`` program; each module registers one."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sprayplan.commands import dryrun, fly, import_, plan, sim, upload, validate, view

SubParsers = Any  # argparse._SubParsersAction is private


@dataclass(frozen=True, slots=True)
class Command:
    """A subcommand: its name, one-line help, arguments and handler."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]

    def register(self, sub: SubParsers) -> None:
        parser = sub.add_parser(self.name, help=self.help, description=self.help)
        self.add_arguments(parser)
        parser.set_defaults(run=self.run)


COMMANDS = (
    Command("validate", validate.HELP, validate.add_arguments, validate.run),
    Command("plan", plan.HELP, plan.add_arguments, plan.run),
    Command("sim", sim.HELP, sim.add_arguments, sim.run),
    Command("dry-run", dryrun.HELP, dryrun.add_arguments, dryrun.run),
    Command("fly", fly.HELP, fly.add_arguments, fly.run),
    Command("upload", upload.HELP, upload.add_arguments, upload.run),
    Command("view", view.HELP, view.add_arguments, view.run),
    Command("import", import_.HELP, import_.add_arguments, import_.run),
)
