"""The one error type the marvis CLI turns into a one-line message and exit code 2."""


class MarvisError(Exception):
    """Bad input (a dataset, checkpoint, video or option) described in one line for the user."""
