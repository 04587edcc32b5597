"""The ``jaxirl`` console script: ``jaxirl train | sweep | experts | info [options]``.

Each subcommand is the module's own command line (``python -m jaxirl.train`` and so on)
with the same flags, help and exit statuses.
"""

from __future__ import annotations

import importlib
import sys

COMMANDS = {
    "train": ("jaxirl.train", "one IRL run (python -m jaxirl.train)"),
    "sweep": ("jaxirl.sweep", "a sweep of K, width methods, methods and seeds"),
    "experts": ("jaxirl.experts.__main__", "train an expert and record demonstrations"),
    "info": ("jaxirl.info", "installed versions and the declared bounds"),
}


def _usage() -> str:
    lines = ["usage: jaxirl {" + ",".join(COMMANDS) + "} [options]", ""]
    lines += [f"  {name:<8} {what}" for name, (_, what) in COMMANDS.items()]
    lines += ["", "jaxirl <command> --help for a command's options"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        print(_usage(), file=sys.stderr)
        print("error: name a command", file=sys.stderr)
        return 2
    if argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"error: unknown command {name!r}; one of {', '.join(COMMANDS)}",
              file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return module.main(rest)


if __name__ == "__main__":
    sys.exit(main())
