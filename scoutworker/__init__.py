"""scoutworker: heterogeneous scout-worker reconnaissance.

The one package the distribution installs. Its subpackages are the project's folders, mapped in at build time
(``pyproject.toml``): the core :mod:`scoutworker.recon` (the algorithm, no I/O), :mod:`scoutworker.sim` (the
world), :mod:`scoutworker.protocol` (what crosses the wire), :mod:`scoutworker.services` (one package per
process) and :mod:`scoutworker.deploy` (the shipped manifests and Zenoh configs). The tools above the services
live here: :mod:`scoutworker.cli` (the ``scoutworker`` command), :mod:`scoutworker.launch` (the launcher),
:mod:`scoutworker.mission` (a mission in one process), :mod:`scoutworker.bench`, :mod:`scoutworker.budgets`,
:mod:`scoutworker.faults` and :mod:`scoutworker.figures`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("scoutworker")
except PackageNotFoundError:                                  # imported from a checkout that is not installed
    __version__ = "0+unknown"
