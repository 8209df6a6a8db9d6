"""Exceptions raised by swarmcov. The CLI turns :class:`ConfigError` into exit status 2."""


class ConfigError(ValueError):
    """An invalid configuration, argument or input file.

    The message names what was wrong and what is allowed, e.g.
    ``robots.radius: must be > 0, got -1``.
    """
