"""The one exception type the CLI turns into a single clear line."""


class RacepathError(Exception):
    """Bad input or an impossible request; the message names the file, row or key."""
