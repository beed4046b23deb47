"""Exception types with messages meant for users (the CLI prints them without a traceback)."""


class GabrilBenchError(Exception):
    """Base class: an error whose message names the problem and the fix."""


class RegistryError(GabrilBenchError):
    """A plugin is missing, duplicated or malformed."""


class DataFormatError(GabrilBenchError):
    """A dataset file is unreadable, unsafe, truncated or inconsistent."""


class DataNotFoundError(GabrilBenchError):
    """A task's demonstration data is not where the suite looked."""


class ConfigError(GabrilBenchError):
    """A method parameter, budget, grid expression or CLI option is invalid."""


class UnavailableError(GabrilBenchError):
    """A task cannot run here (for example: no CARLA server configured)."""
