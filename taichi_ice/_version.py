"""The package's version, the one place it is written: pyproject.toml reads it
(``[tool.setuptools.dynamic]``), ``taichi_ice.__version__``, ``taichi-ice --version`` and
the output files' ``history`` and ``source`` attributes import it.  CHANGELOG.md has a
section for each release."""
__version__ = "0.2.0.dev0"
