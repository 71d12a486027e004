"""Input/output: the HDF5 trajectory (schema, writer, reader), checkpoints and the run lock.

Only :mod:`mpfield.io.schema` spells dataset names; see docs/output.md for the layout.
"""

from .schema import SCHEMA_VERSION
from .trajectory import Extrusions, Trajectory, open_trajectory
from .writer import Frame, TrajectoryWriter
from .checkpoint import Checkpoint, latest_checkpoint, read_checkpoint, write_checkpoint

__all__ = ["SCHEMA_VERSION", "Extrusions", "Frame", "Trajectory", "TrajectoryWriter", "open_trajectory",
           "Checkpoint", "latest_checkpoint", "read_checkpoint", "write_checkpoint"]
