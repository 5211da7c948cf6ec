"""Exceptions of the sim package."""


class StepbenchError(Exception):
    """Base class of every error stepbench raises on purpose."""


class ConfigError(StepbenchError, ValueError):
    """Bad input: an unknown name, a value out of range. CLIs turn it into exit code 2."""


class AssetError(StepbenchError):
    """A robot description or mesh could not be found in the installed packages."""
