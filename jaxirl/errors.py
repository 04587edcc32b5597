"""What the commands share at their edge: the error a user's input causes (reported as
one ``error:`` line) and the ``--help`` formatter."""

import argparse


class UserError(ValueError):
    """A bad input from the user: reported as one line, exit status 2.

    The one base of every input error the toolkit raises (bad demonstrations
    ``DemosError``, unreadable checkpoints ``CheckpointError``, K, width methods, CLI
    values); the commands catch only it (and ``OSError``), so any other exception, a
    bug's ``ValueError`` included, keeps its traceback. A ``ValueError`` subclass, so
    ``except ValueError`` in callers still works.
    """


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with ``(default: X)`` only where X is what happens: not for flags
    (their help says what they switch) nor for options whose default is None (their
    help says where the default comes from)."""

    def _get_help_string(self, action):
        if action.default is None or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)
