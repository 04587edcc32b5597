"""What the commands share at their edge: the error a user's input causes (reported as
one ``error:`` line) and the ``--help`` formatter."""

import argparse


class UserError(Exception):
    """A bad input from the user: reported as one line, exit status 2."""


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with ``(default: X)`` only where X is what happens: not for flags
    (their help says what they switch) nor for options whose default is None (their
    help says where the default comes from)."""

    def _get_help_string(self, action):
        if action.default is None or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)
