"""The one error type the CLI turns into a one-line message and exit code 2."""


class AquaSimError(Exception):
    """Bad input or an unusable environment, described in one line for the user."""
