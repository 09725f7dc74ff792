"""`python -m cream <command> [key=value ...]`, and the console scripts `cream-<command>`.

The same commands as the root scripts (train.py, eval.py, ...), from any folder: a wheel install ships the
configs as `cream/conf`, and runs write below the current folder (`paths.root_dir`, or $CREAM_ROOT).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

# command -> (task module, task function, config name in conf/)
COMMANDS = {
    "train": ("cream.tasks.train", "train", "train"),
    "eval": ("cream.tasks.evaluate", "evaluate", "eval"),
    "report": ("cream.tasks.report", "report", "report"),
    "export": ("cream.tasks.export", "export", "export"),
    "bench": ("cream.tasks.bench", "bench", "bench"),
    "check_data": ("cream.tasks.check_data", "check_data", "check_data"),
    "predict": ("cream.tasks.predict", "predict", "predict"),
    "prune": ("cream.tasks.prune", "prune", "prune"),
    "slam": ("cream.tasks.slam", "slam", "slam"),
    "ate": ("cream.tasks.slam", "score", "ate"),
}


def launch(command: str) -> None:
    """Run one command with Hydra on sys.argv[1:] (its overrides)."""
    from cream.cli import run

    module, function, config = COMMANDS[command]
    run(getattr(importlib.import_module(module), function), config)


def main() -> None:
    """`cream-train ...` runs train; `python -m cream train ...` takes the command from the first argument."""
    script = Path(sys.argv[0]).name
    if script.startswith("cream-") and script[len("cream-") :].replace("-", "_") in COMMANDS:
        return launch(script[len("cream-") :].replace("-", "_"))
    if len(sys.argv) < 2 or sys.argv[1] not in COMMANDS:
        given = f"unknown command '{sys.argv[1]}'" if len(sys.argv) > 1 else "no command"
        print(f"error: {given}: python -m cream <{'|'.join(COMMANDS)}> [key=value ...]", file=sys.stderr)
        sys.exit(2)
    command = sys.argv.pop(1)
    sys.argv[0] = f"cream {command}"
    launch(command)


if __name__ == "__main__":
    main()
