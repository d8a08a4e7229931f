"""Exceptions raised at the boundary of dualopt."""

from __future__ import annotations


class ConfigError(ValueError):
    """Invalid configuration, naming the offending field.

    Parameters
    ----------
    field : str
        Name of the configuration field (as the user spells it).
    message : str
        What is wrong with it.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")
