"""The one exception type the CLI turns into a single clear line."""


class RacepathError(Exception):
    """Bad input or an impossible request; the message names the file, row or key.

    The message is always one line: a line break inside it (a key of a file that holds one, a
    message of a library) is shown escaped, as ``\\n``."""

    def __str__(self) -> str:
        text = super().__str__()
        return text.replace("\r", "\\r").replace("\n", "\\n") if "\n" in text or "\r" in text else text
