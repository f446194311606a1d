"""The package's one user-facing error, a leaf of the import graph: the case loader
(:mod:`taichi_ice.config`), the domain keys' checks (:mod:`taichi_ice.domain.keys`) and
every reader raise it, and the command line prints it as one line (exit 2)."""


class ConfigError(ValueError):
    """A case that cannot be run; the message is one line for the user."""
