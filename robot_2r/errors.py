"""The package's one error class."""


class Robot2RError(Exception):
    """Any error robot_2r reports to its user: bad configuration, bad bag, failed run.

    The message is meant to be printed as one line; it names the field or file at fault.
    """
