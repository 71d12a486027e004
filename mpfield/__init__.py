"""mpfield: multi-phase-field simulator of epithelial monolayers with fluctuating junctional adhesion.

Public API::

    from mpfield import Config, Simulation, SimulationError, ConfigError, open_trajectory
"""

__version__ = "0.2.1"

from .errors import ConfigError, MpfieldError, SchemaError, SimulationError

__all__ = ["__version__", "Config", "Simulation", "SimulationError", "ConfigError", "MpfieldError",
           "SchemaError", "open_trajectory"]


def __getattr__(name):
    # Lazy: importing mpfield must not compile kernels, import h5py or even numpy (the ``mpfield``
    # command installs its start-up signal handlers first: :mod:`mpfield._entry`).
    if name == "Config":
        from .config import Config
        return Config
    if name == "Simulation":
        from .engine.simulation import Simulation
        return Simulation
    if name == "open_trajectory":
        from .io.trajectory import open_trajectory
        return open_trajectory
    raise AttributeError(f"module 'mpfield' has no attribute {name!r}")
