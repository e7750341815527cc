"""The ``ferl`` command line, the top layer of ferl: each command parses its options, calls the library
and shows the outcome.

- :mod:`ferl.cli.app`: the app, its command groups and consoles, errors (one red line, exit status 2) and
  interruptions (exit status 130 or 143);
- :mod:`ferl.cli.options`: the options several commands share;
- :mod:`ferl.cli.train`: ``ferl train TASK``, one command per task of the table of tasks;
- :mod:`ferl.cli.sweep`: ``ferl sweep``; :mod:`ferl.cli.report`: ``ferl report``;
- :mod:`ferl.cli.reproduce`: ``ferl reproduce TASK``, one command per task with a shipped preset;
- :mod:`ferl.cli.evaluate`: ``ferl evaluate`` and ``ferl animate``;
- :mod:`ferl.cli.bench`: ``ferl bench``.
"""

from __future__ import annotations

# The command modules add their commands to the app when imported, in the order ``ferl --help`` lists them.
from ferl.cli import bench, sweep, report, evaluate, train, reproduce  # noqa: F401  # isort: skip
from ferl.cli.app import app
from ferl.cli.train import COMPILING

__all__ = ["COMPILING", "app", "main"]


def main():
    app()
