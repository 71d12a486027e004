"""Exception hierarchy of mpfield.

``MpfieldError`` is the base; ``ConfigError`` is raised for invalid input (one-line message naming
the key, the value and what is allowed), ``SimulationError`` when a run's health check fails
(naming step, time, cell and the likely cause), ``SchemaError`` when a file does not match the
expected output layout.
"""

from __future__ import annotations


class MpfieldError(Exception):
    """Base class of every error raised on purpose by mpfield."""


class ConfigError(MpfieldError, ValueError):
    """An invalid configuration value, key or file."""


class SimulationError(MpfieldError, RuntimeError):
    """A failed health check during a run.

    Attributes
    ----------
    step : int
        Integer step index at which the failure was detected.
    t : float
        Simulation time of that step (t = 0 is the start of measurement).
    cell : int or None
        Index of the offending cell, when one is to blame.
    cause : str
        Short machine-readable cause: ``"nonfinite"``, ``"range"``, ``"leak"``, ``"area"``.
    """

    def __init__(self, message: str, *, step: int = -1, t: float = float("nan"),
                 cell: int | None = None, cause: str = ""):
        super().__init__(message)
        self.step, self.t, self.cell, self.cause = step, t, cell, cause


class SchemaError(MpfieldError):
    """A file that does not follow the mpfield output layout (or an unsupported version of it)."""


class WriteError(MpfieldError):
    """Writing the output failed (disk full, file-size limit, I/O error): the run stopped without
    writing anything more; the frames before and the last checkpoint are kept (exit status 1)."""


class Interrupted(MpfieldError):
    """A run or a sweep stopped on SIGTERM / SIGINT after its state was checkpointed.

    ``signum`` is the signal, ``exit_code`` = 128 + signum (the command line's exit status); the
    message says how to continue (``resume_hint``).
    """

    def __init__(self, signum: int, what: str, resume_hint: str):
        import signal
        self.signum, self.exit_code = signum, 128 + signum
        super().__init__(f"{what} interrupted by {signal.Signals(signum).name} at a checkpoint; "
                         f"continue with: {resume_hint}")
