"""Exceptions that reach the user as a clear message and an exit code, never a traceback."""


class UserError(Exception):
    """Bad input from the user: the CLI prints the message and exits with code 2."""

    exit_code = 2


class ConfigError(UserError):
    """A configuration file is wrong; the message names the file and the key path."""

    def __init__(self, message: str, path: str | None = None, key: str | None = None):
        where = ""
        if path:
            where = f"{path}: "
        if key:
            where += f"{key}: "
        super().__init__(where + message)
        self.message = message
        self.path = path
        self.key = key

    def in_file(self, path: str) -> "ConfigError":
        """The same error, named in the file ``path`` (a validator raises without one)."""
        return ConfigError(self.message, path=path, key=self.key)
