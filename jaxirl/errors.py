"""The error a user's input causes: the commands report it as one ``error:`` line."""


class UserError(Exception):
    """A bad input from the user: reported as one line, exit status 2."""
