"""The one definition of every run parameter: a tree of frozen dataclasses, validated once at load.

Each TOML table is a dataclass; each key is a field whose metadata holds its unit and meaning
(``docs`` and the README's config reference are generated from it, see :func:`reference_table`).
``Config.from_toml(path, overrides)`` and ``Config.from_dict(mapping)`` both validate and raise
:class:`mpfield.ConfigError` with a one-line message naming the key, the value and what is allowed.
Symbols follow the paper (Graham & Rozman) and ``docs/model.md``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ConfigError
from .geometry import (disc_area, disc_box_side, disc_profile, grid_ceil, grid_floor, halo_width,
                       largest_box_side)

ADHESION_FORMS = ("regularised", "squared", "linear")
VELOCITY_MODES = ("local", "cell", "pressure")


def _f(default, unit: str, doc: str, key: str | None = None):
    return field(default=default, metadata={"unit": unit, "doc": doc, "key": key})


def _fail(table: str, key: str, value, allowed: str):
    raise ConfigError(f"[{table}] {key} = {value!r} is invalid: {allowed}")


def _is_multiple(x: float, dt: float) -> bool:
    n = x / dt
    return abs(n - round(n)) <= 1e-9 * max(1.0, abs(n))


@dataclass(frozen=True)
class DomainParams:
    """[domain]: the periodic lattice."""
    Lx: int = _f(150, "sites", "lattice size along x (periodic)")
    Ly: int = _f(130, "sites", "lattice size along y (periodic)")

    def __post_init__(self):
        for k in ("Lx", "Ly"):
            if getattr(self, k) <= 0:
                _fail("domain", k, getattr(self, k), "must be a positive integer")


COLLAPSE_MODES = ("stop", "extrude")     # cells.on_collapse
# smallest domain area per cell, as a fraction of the target area pi R^2: below it the area constraint
# cannot be met and the tissue collapses within tens of steps (the paper's density is 0.97)
MIN_AREA_PER_CELL = 0.5


@dataclass(frozen=True)
class CellsParams:
    """[cells]: the hexagonal initial tissue (MODEL §6)."""
    nx: int = _f(10, "cells", "cells per row of the hexagonal lattice")
    ny: int = _f(10, "cells", "rows of the hexagonal lattice (must be even)")
    R: float = _f(8.0, "sites", "target radius R; target area pi R^2")
    init_radius: float | None = _f(None, "sites", "radius r0 of the initial discs (default R/2)")
    on_collapse: str = _f("stop", "-", "a cell whose area falls below extrude_area: 'stop' the run (health check) "
                          "or 'extrude' (remove the cell, go on)")
    extrude_area: float = _f(0.05, "pi R^2", "area below which a cell has collapsed (fraction of pi R^2)")

    def __post_init__(self):
        for k in ("nx", "ny"):
            if getattr(self, k) <= 0:
                _fail("cells", k, getattr(self, k), "must be a positive integer")
        if self.ny % 2:
            _fail("cells", "ny", self.ny, "must be even (hexagonal rows tile the periodic domain in pairs)")
        if not self.R > 0:
            _fail("cells", "R", self.R, "must be > 0")
        if self.init_radius is not None and not self.init_radius > 0:
            _fail("cells", "init_radius", self.init_radius, "must be > 0")
        if self.on_collapse not in COLLAPSE_MODES:
            _fail("cells", "on_collapse", self.on_collapse, f"allowed: {', '.join(map(repr, COLLAPSE_MODES))}")
        if not 0 < self.extrude_area < 1:
            _fail("cells", "extrude_area", self.extrude_area, "must lie in (0, 1) (a fraction of pi R^2)")

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny


@dataclass(frozen=True)
class ModelParams:
    """[model]: free-energy and mobility parameters (MODEL §2–3)."""
    gamma: float = _f(1.4, "energy", "Cahn-Hilliard stiffness gamma (gamma/lambda is an energy density)")
    lam: float = _f(2.0, "sites", "interface width lambda")
    mu: float = _f(120.0, "energy", "area-constraint strength mu")
    kappa: float = _f(1.5, "energy", "repulsion strength kappa (ordered pairs: celadro's kappa is 2 kappa)")
    xi: float = _f(3.0, "energy time / site^2", "friction coefficient xi")
    J0: float = _f(0.01, "1 / (energy time)", "relaxation rate J0")
    D_phi: float = _f(0.0, "1 / sqrt(time)", "amplitude of the interface-localised field noise")
    velocity: str = _f("local", "-", "velocity reading: 'local' (v = mu grad phi / xi), 'cell' (rigid, own mu) or 'pressure' (rigid, interaction pressure of all cells; celadro's)")

    def __post_init__(self):
        for k in ("gamma", "lam", "xi", "J0"):
            if not getattr(self, k) > 0:
                _fail("model", k, getattr(self, k), "must be > 0")
        for k in ("mu", "kappa", "D_phi"):
            if not getattr(self, k) >= 0:
                _fail("model", k, getattr(self, k), "must be >= 0")
        if self.velocity not in VELOCITY_MODES:
            _fail("model", "velocity", self.velocity, f"allowed: {', '.join(map(repr, VELOCITY_MODES))}")


@dataclass(frozen=True)
class Pin:
    """One [[adhesion.pins]] entry: omega of pair `cells` held at `omega` for start <= t < end."""
    cells: tuple[int, int] = _f((0, 1), "-", "the two cell indices i = iy*nx + ix")
    omega: float = _f(0.0, "energy", "pinned adhesion value")
    start: float = _f(0.0, "time", "start of the window (t at the start of a step)")
    end: float = _f(0.0, "time", "end of the window (exclusive)")

    def __post_init__(self):
        c = self.cells
        if not (isinstance(c, (list, tuple)) and len(c) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in c)):
            _fail("adhesion.pins", "cells", c, "must be a list of two cell indices")
        object.__setattr__(self, "cells", (int(c[0]), int(c[1])))
        if c[0] == c[1]:
            _fail("adhesion.pins", "cells", list(c), "the two cells must differ")
        if min(c) < 0:
            _fail("adhesion.pins", "cells", list(c), "cell indices must be >= 0")
        if not self.end > self.start:
            _fail("adhesion.pins", "end", self.end, f"must be > start = {self.start!r}")

    @property
    def pair(self) -> tuple[int, int]:
        return (min(self.cells), max(self.cells))


@dataclass(frozen=True)
class AdhesionParams:
    """[adhesion]: the junctional adhesions omega_ij and their OU process (MODEL §2, §4)."""
    form: str = _f("regularised", "-", "adhesion form: 'regularised' (default), 'squared' (paper literal), 'linear'")
    mean: float = _f(0.0, "energy", "OU mean omega0 (also the value of a new pair)")
    sigma: float = _f(0.0, "energy", "OU long-time standard deviation sigma")
    tau: float = _f(1000.0, "time", "OU persistence time tau")
    cap: float = _f(0.1, "-", "width c of the C1 cap of b(phi) above phi = 1 (regularised form)")
    smoothing: int | None = _f(None, "passes", "binomial smoothing passes n (default max(1, round((lam/2)^2)))")
    pins: tuple[Pin, ...] = _f((), "-", "protocol pins [[adhesion.pins]]")

    def __post_init__(self):
        if self.form not in ADHESION_FORMS:
            _fail("adhesion", "form", self.form, f"allowed: {', '.join(map(repr, ADHESION_FORMS))}")
        if not self.sigma >= 0:
            _fail("adhesion", "sigma", self.sigma, "must be >= 0")
        if not self.tau > 0:
            _fail("adhesion", "tau", self.tau, "must be > 0")
        if not self.cap > 0:
            _fail("adhesion", "cap", self.cap, "must be > 0")
        if self.smoothing is not None and self.smoothing < 0:
            _fail("adhesion", "smoothing", self.smoothing, "must be >= 0")
        windows: dict[tuple[int, int], list[Pin]] = {}
        for p in self.pins:
            for q in windows.setdefault(p.pair, []):
                if p.start < q.end and q.start < p.end:
                    _fail("adhesion.pins", "cells", list(p.pair),
                          f"two pins on this pair overlap in time ([{q.start}, {q.end}) and [{p.start}, {p.end}))")
            windows[p.pair].append(p)

    @property
    def n_smooth(self) -> int:
        """Number of smoothing passes actually used (0 for the squared and linear forms)."""
        return 0 if self.form != "regularised" else int(self.smoothing)


@dataclass(frozen=True)
class NeighboursParams:
    """[neighbours]: the geometric neighbour criterion (MODEL §4)."""
    overlap: float = _f(1.0, "sites", "cells are neighbours when sum_x phi_i phi_j >= overlap")

    def __post_init__(self):
        if not self.overlap > 0:
            _fail("neighbours", "overlap", self.overlap, "must be > 0")


@dataclass(frozen=True)
class BoxParams:
    """[box]: the cropped per-cell boxes (MODEL §1, §5 step 5).

    ``size = "auto"`` (default): every cell has its own rectangular box that follows it, sides
    growing by ``step`` where the field on the border exceeds ``grow`` and shrinking where the
    ``step + 1`` outer rows stay at or below ``shrink``; sizes are ``min + k step`` up to ``max``.
    An integer: today's fixed square box of that side for every cell, re-centred on its cell.
    """
    size: int | str = _f("auto", "sites", "'auto' (boxes follow their cells) or the side B of a fixed square box")
    leak: float = _f(1e-3, "-", "largest phi allowed on a box border (a fixed box, or an auto box at box.max)")
    min: int = _f(16, "sites", "auto: smallest box side")
    max: int | None = _f(None, "sites", "auto: largest box side (default: as large as the domain allows)")
    step: int = _f(4, "sites", "auto: a side moves in or out by this many sites")
    grow: float | None = _f(None, "-", "auto: a side whose border row has phi above this moves out by step (default leak / 5)")
    shrink: float | None = _f(None, "-", "auto: a side whose step + 1 outer rows have abs(phi) at most this moves in by step (default leak / 50)")

    def __post_init__(self):
        if isinstance(self.size, str):
            if self.size != "auto":
                _fail("box", "size", self.size, "must be 'auto' or a positive integer")
        elif isinstance(self.size, bool) or not isinstance(self.size, int) or self.size <= 0:
            _fail("box", "size", self.size, "must be 'auto' or a positive integer")
        if not 0 < self.leak < 1:
            _fail("box", "leak", self.leak, "must lie in (0, 1)")
        if self.step <= 0:
            _fail("box", "step", self.step, "must be a positive integer")
        if self.min < 2 * self.step or self.min < 8:
            _fail("box", "min", self.min, f"must be at least 8 and at least 2 box.step = {2 * self.step}")
        if self.max is not None and self.max < self.min:
            _fail("box", "max", self.max, f"must be at least box.min = {self.min}")
        # the thresholds follow box.leak unless given; they matter (and are checked) for auto boxes only
        if self.grow is None:
            object.__setattr__(self, "grow", self.leak / 5)
        if self.shrink is None:
            object.__setattr__(self, "shrink", self.leak / 50)
        if self.auto and not 0 < self.grow < self.leak:
            _fail("box", "grow", self.grow, f"must lie in (0, box.leak = {self.leak:g})")
        if self.auto and not 0 < self.shrink < self.grow:
            _fail("box", "shrink", self.shrink, f"must lie in (0, box.grow = {self.grow:g})")

    @property
    def auto(self) -> bool:
        """True when boxes follow their cells (``size = "auto"``)."""
        return self.size == "auto"


@dataclass(frozen=True)
class TimeParams:
    """[time]: the clock (MODEL §5–6). t runs from -equilibrate to duration; dt = 1/substeps."""
    substeps: int = _f(5, "1/time", "time steps per unit time (dt = 1/substeps)")
    equilibrate: float = _f(30000.0, "time", "equilibration before t = 0")
    duration: float = _f(180000.0, "time", "measurement time T")
    output_every: float = _f(1000.0, "time", "time between output frames")

    def __post_init__(self):
        if self.substeps <= 0:
            _fail("time", "substeps", self.substeps, "must be a positive integer")
        if not self.equilibrate >= 0:
            _fail("time", "equilibrate", self.equilibrate, "must be >= 0")
        for k in ("duration", "output_every"):
            if not getattr(self, k) > 0:
                _fail("time", k, getattr(self, k), "must be > 0")
        for k in ("equilibrate", "duration", "output_every"):
            if not _is_multiple(getattr(self, k), self.dt):
                _fail("time", k, getattr(self, k), f"must be a multiple of dt = 1/substeps = {self.dt!r}")
        if self.duration < self.output_every:
            _fail("time", "duration", self.duration, f"must be at least time.output_every = {self.output_every!r}: "
                  "a shorter run writes only the frame at t = 0 and its end state in no frame")

    @property
    def dt(self) -> float:
        return 1.0 / self.substeps

    def steps(self, duration: float) -> int:
        """Number of steps in `duration` (a multiple of dt)."""
        return int(round(duration * self.substeps))

    @property
    def n_equilibrate(self) -> int:
        return self.steps(self.equilibrate)

    @property
    def n_total(self) -> int:
        return self.steps(self.equilibrate) + self.steps(self.duration)


@dataclass(frozen=True)
class RunParams:
    """[run]: reproducibility."""
    seed: int = _f(0, "-", "seed of the run's random-number generator")

    def __post_init__(self):
        if self.seed < 0:
            _fail("run", "seed", self.seed, "must be >= 0")
        if self.seed >= 2 ** 64:
            _fail("run", "seed", self.seed, "must be < 2**64 (it is stored as an unsigned 64-bit integer)")


@dataclass(frozen=True)
class OutputParams:
    """[output]: the HDF5 trajectory."""
    path: str | None = _f(None, "-", "output file (default <config stem>.h5 beside the config; for a config shipped in configs/, in the current directory)")
    fields_every: int = _f(10, "frames", "store fields every this many frames (0 = never)")
    equilibration_frames: bool = _f(False, "-", "also write frames at negative times to equilibration/")
    checkpoint_seconds: float = _f(300.0, "s", "wall time between checkpoints")

    def __post_init__(self):
        if self.fields_every < 0:
            _fail("output", "fields_every", self.fields_every, "must be >= 0 (0 = never)")
        if not self.checkpoint_seconds > 0:
            _fail("output", "checkpoint_seconds", self.checkpoint_seconds, "must be > 0")


@dataclass(frozen=True)
class InitParams:
    """[init]: where the initial tissue comes from."""
    from_: str | None = _f(None, "-", "start from this trajectory or checkpoint file (default: hexagonal lattice)", key="from")
    frame: int | None = _f(None, "frames", "frame of `from` to start from (default: last frame with fields)")
    sha256: str | None = _f(None, "-", "sha256 of the state read from `from` (written by a run into its stored "
                                       "config, and by sweep plan: a source that has changed since is refused)")


_SECTIONS = {
    "domain": DomainParams, "cells": CellsParams, "model": ModelParams, "adhesion": AdhesionParams,
    "neighbours": NeighboursParams, "box": BoxParams, "time": TimeParams, "run": RunParams,
    "output": OutputParams, "init": InitParams,
}


def _keys(cls) -> dict[str, dataclasses.Field]:
    return {(f.metadata.get("key") or f.name): f for f in dataclasses.fields(cls)}


def _suggest(name: str, choices) -> str:
    m = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f" (did you mean '{m[0]}'?)" if m else ""


def _coerce(table: str, key: str, value, f: dataclasses.Field):
    """Check the TOML type of `value` against the field's annotation."""
    ann = str(f.type)
    optional = "None" in ann
    if value is None and optional:
        return None
    base = ann.replace(" | None", "").strip()
    if base == "bool":
        if not isinstance(value, bool):
            _fail(table, key, value, "must be true or false")
        return value
    if base == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            _fail(table, key, value, "must be an integer")
        return value
    if base == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(table, key, value, "must be a number")
        v = float(value)
        if not math.isfinite(v):
            _fail(table, key, value, "must be finite")
        return v
    if base == "int | str":        # box.size: an integer or a keyword
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, bool) or not isinstance(value, (int, str)):
            _fail(table, key, value, "must be an integer or a string")
        return value
    if base == "str":
        if not isinstance(value, str):
            _fail(table, key, value, "must be a string")
        return value
    return value


def _build_section(table: str, cls, data: Mapping[str, Any]):
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{table}] must be a table, got {data!r}")
    fields = _keys(cls)
    if cls is Pin:
        missing = [k for k in fields if k not in data]
        if missing:
            raise ConfigError(f"[adhesion.pins] entry {dict(data)!r} is missing {', '.join(map(repr, missing))} "
                              f"(every pin needs cells, omega, start, end)")
    kwargs = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"[{table}] unknown key '{key}'{_suggest(key, fields)}; "
                              f"valid keys: {', '.join(fields)}")
        f = fields[key]
        if table == "adhesion" and key == "pins":
            if not isinstance(value, (list, tuple)):
                _fail(table, key, value, "must be an array of tables [[adhesion.pins]]")
            value = tuple(p if isinstance(p, Pin) else _build_section("adhesion.pins", Pin, p) for p in value)
        elif table == "adhesion.pins" and key == "cells":
            if not isinstance(value, (list, tuple)):
                _fail(table, key, value, "must be a list of two cell indices")
            value = tuple(value)
        else:
            value = _coerce(table, key, value, f)
        kwargs[f.name] = value
    return cls(**kwargs)


@dataclass(frozen=True)
class Config:
    """The whole run configuration; every value validated, defaults filled in."""
    domain: DomainParams = field(default_factory=DomainParams)
    cells: CellsParams = field(default_factory=CellsParams)
    model: ModelParams = field(default_factory=ModelParams)
    adhesion: AdhesionParams = field(default_factory=AdhesionParams)
    neighbours: NeighboursParams = field(default_factory=NeighboursParams)
    box: BoxParams = field(default_factory=BoxParams)
    time: TimeParams = field(default_factory=TimeParams)
    run: RunParams = field(default_factory=RunParams)
    output: OutputParams = field(default_factory=OutputParams)
    init: InitParams = field(default_factory=InitParams)

    def __post_init__(self):
        # resolve defaults that depend on other tables
        if self.cells.init_radius is None:
            object.__setattr__(self, "cells", dataclasses.replace(self.cells, init_radius=self.cells.R / 2))
        if self.adhesion.smoothing is None:
            n = max(1, round((self.model.lam / 2) ** 2))
            object.__setattr__(self, "adhesion", dataclasses.replace(self.adhesion, smoothing=n))
        d, R, lam, bx = self.domain, self.cells.R, self.model.lam, self.box
        halo = self.halo
        r0 = self.cells.init_radius
        if bx.auto:
            lim = self.box_limits
            if min(lim) < bx.min:
                _fail("box", "min", bx.min, f"too large for the domain {d.Lx} x {d.Ly}: the largest box it allows "
                      f"is {lim[0]} x {lim[1]} (a box must be smaller than the period and, with the adhesion "
                      f"halo {halo}, at most twice it)")
            dom = self.domain_box_limits
            if bx.max is not None and bx.max > max(dom):
                _fail("box", "max", bx.max, f"too large for the domain {d.Lx} x {d.Ly}: at most {max(dom)}")
            side = self.initial_box_side
            if side > min(lim):
                if bx.max is not None and min(lim) < min(dom):
                    _fail("box", "max", bx.max, f"too small: the initial disc (cells.init_radius = {r0:g}) needs a "
                          f"{side}-site box")
                _fail("cells", "init_radius", r0, f"too large: the initial disc needs a {side}-site box, the domain "
                      f"allows {min(lim)}")
        else:
            B = bx.size
            if B >= min(d.Lx, d.Ly):
                _fail("box", "size", B, f"must be smaller than the domain (min(Lx, Ly) = {min(d.Lx, d.Ly)}): "
                                        "a box spanning the period would join its own borders")
            need = math.ceil(2 * R + 4 * lam)
            if B < need:
                _fail("box", "size", B, f"too small for R = {R} and lam = {lam}: need at least 2R + 4 lam = {need}")
            if B + 2 * halo > 2 * min(d.Lx, d.Ly):
                _fail("box", "size", B, f"box plus adhesion halo ({B + 2 * halo}) must not exceed twice the domain")
            edge = disc_profile(B / 2 - 1, r0, lam)
            if edge > bx.leak:
                _fail("cells", "init_radius", r0, f"too large for box.size = {B}: the initial disc has "
                      f"phi = {edge:.2g} > box.leak on the box border")
        sha = self.init.sha256
        if sha is not None and not (len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
            _fail("init", "sha256", sha, "must be 64 lower-case hex digits (a sha256)")
        if self.init.from_ is None:
            a0 = disc_area(r0, lam) / (math.pi * R * R)
            if self.cells.extrude_area >= a0:
                _fail("cells", "extrude_area", self.cells.extrude_area, f"must be below the area of the initial discs "
                      f"({a0:.3g} pi R^2 for init_radius = {r0:g}): every cell would collapse at the first step")
        n = self.cells.n_cells
        per_cell = d.Lx * d.Ly / n / (math.pi * R * R)
        if per_cell < MIN_AREA_PER_CELL:
            key = "nx" if self.cells.nx >= self.cells.ny else "ny"
            _fail("cells", key, getattr(self.cells, key), f"too many cells for the domain: {n} cells of target area "
                  f"pi R^2 = {math.pi * R * R:.3g} on {d.Lx} x {d.Ly} leave {per_cell:.2f} pi R^2 each (at least "
                  f"{MIN_AREA_PER_CELL} needed; at most {int(d.Lx * d.Ly / (MIN_AREA_PER_CELL * math.pi * R * R))} "
                  f"cells fit): use fewer cells, a smaller cells.R or a larger domain")
        for p in self.adhesion.pins:
            if max(p.cells) >= n:
                _fail("adhesion.pins", "cells", list(p.cells), f"cell indices must be < nx*ny = {n}")
            for k in ("start", "end"):
                v = getattr(p, k)
                if math.isfinite(v) and not _is_multiple(v, self.time.dt):
                    _fail("adhesion.pins", k, v, f"must be a multiple of dt = 1/substeps = {self.time.dt!r} "
                                                 "(pin windows are whole steps)")

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any] | None = None) -> "Config":
        """Build and validate from a nested mapping with the TOML's tables as keys."""
        mapping = dict(mapping or {})
        sections = {}
        for table, data in mapping.items():
            if table not in _SECTIONS:
                raise ConfigError(f"unknown table [{table}]{_suggest(table, _SECTIONS)}; "
                                  f"valid tables: {', '.join(_SECTIONS)}")
            sections[table] = _build_section(table, _SECTIONS[table], data)
        return cls(**sections)

    @classmethod
    def from_toml(cls, path, overrides: Mapping[str, Any] | None = None) -> "Config":
        """Read a TOML file, apply dotted-key overrides (``{"adhesion.sigma": 1.1}``), validate."""
        return cls.from_dict(apply_overrides(read_toml(path, "config file"), overrides or {}))

    @classmethod
    def from_toml_text(cls, text: str, overrides: Mapping[str, Any] | None = None,
                       source: str = "<string>") -> "Config":
        return cls.from_dict(apply_overrides(parse_toml(text, source), overrides or {}))

    def replace(self, overrides: Mapping[str, Any]) -> "Config":
        """A new validated Config with dotted-key overrides applied."""
        return Config.from_dict(apply_overrides(self.to_dict(), overrides))

    # ---- export -------------------------------------------------------------------------------
    def to_dict(self, *, include_output_path: bool = True) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for table, cls in _SECTIONS.items():
            sec = getattr(self, table)
            d = {}
            for key, f in _keys(cls).items():
                v = getattr(sec, f.name)
                if table == "adhesion" and key == "pins":
                    v = [{"cells": list(p.cells), "omega": p.omega, "start": p.start, "end": p.end} for p in v]
                if table == "output" and key == "path" and not include_output_path:
                    continue
                if table == "box" and (key, v) in (("grow", sec.leak / 5), ("shrink", sec.leak / 50)):
                    continue      # the default that follows box.leak: left out, so it follows a changed leak
                if v is None:
                    continue
                d[key] = v
            out[table] = d
        return out

    def to_toml(self, *, include_output_path: bool = False) -> str:
        """The fully resolved config as TOML text (defaults filled in), loadable by from_toml."""
        return dump_toml(self.to_dict(include_output_path=include_output_path))

    # ---- derived quantities -------------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        return self.cells.n_cells

    @property
    def dt(self) -> float:
        return self.time.dt

    @property
    def halo(self) -> int:
        """Halo width 2n+1 [sites] of the adhesion stencil S^n L S^n (MODEL §3)."""
        return halo_width(self.adhesion.n_smooth)

    def _grid_limits(self, cap: int | None) -> tuple[int, int]:
        bx, d, h = self.box, self.domain, self.halo
        out = []
        for L in (d.Lx, d.Ly):
            top = largest_box_side(L, h)
            if cap is not None:
                top = min(top, cap)
            out.append(grid_floor(top, bx.min, bx.step))
        return out[0], out[1]

    @property
    def domain_box_limits(self) -> tuple[int, int]:
        """Largest box side per axis (x, y) the domain allows: below the period L and, with the
        adhesion halo, at most 2 L, on the grid box.min + k box.step."""
        return self._grid_limits(None)

    @property
    def box_limits(self) -> tuple[int, int]:
        """Largest box side per axis (x, y): :attr:`domain_box_limits`, capped by box.max (rounded
        down to the grid box.min + k box.step) when given."""
        return self._grid_limits(self.box.max)

    @property
    def initial_box_side(self) -> int:
        """Side of every cell's box at the start: the fixed box.size, or (auto) the smallest size on
        the grid whose border holds the initial disc (:func:`~mpfield.geometry.disc_profile` of radius
        r0 = cells.init_radius) at or below box.shrink."""
        bx = self.box
        if not bx.auto:
            return bx.size
        # a border a little above shrink (origin_for_centre rounds) just means the box does not shrink at once
        need = disc_box_side(self.cells.init_radius, self.model.lam, bx.shrink)
        return grid_ceil(need, bx.min, bx.step)


def parse_value(raw: str) -> Any:
    """A string read as a TOML value (``1.1``, ``[60]``, ``true``); anything else stays the string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def parse_override(item: str, option: str = "--set") -> tuple[str, Any]:
    """Parse ``key.path=value``; the value is read as a TOML value (bare words become strings).
    ``option`` names the command-line option in the error message."""
    if "=" not in item:
        raise ConfigError(f"{option} {item!r}: expected KEY=VALUE, e.g. adhesion.sigma=1.1")
    key, raw = item.split("=", 1)
    return key.strip(), parse_value(raw.strip())


def parse_toml(text: str, source: str = "<string>") -> dict:
    """``tomllib.loads`` with a ConfigError naming ``source`` (and the line) on malformed TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"malformed TOML in {source}: {e}") from None


def read_text(path, what: str = "config file") -> str:
    """A file's text; a missing or unreadable file is a ConfigError naming ``what``."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {path}") from None
    except OSError as e:
        raise ConfigError(f"cannot read {what} {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {path} is not a text (UTF-8 TOML) file") from None


def read_toml(path, what: str = "config file") -> dict:
    """Read and parse a TOML file; a missing, unreadable or malformed file is a ConfigError naming ``what``."""
    return parse_toml(read_text(path, what), f"{what} {path}")


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """Merge dotted-key overrides into a nested dict (copy); unknown keys are caught on validation."""
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in data.items()}
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if len(parts) != 2:
            raise ConfigError(f"--set {dotted!r}: keys have the form table.key (e.g. adhesion.sigma)")
        table, key = parts
        if table not in _SECTIONS:
            raise ConfigError(f"unknown table [{table}] in --set {dotted}{_suggest(table, _SECTIONS)}")
        out.setdefault(table, {})
        if not isinstance(out[table], dict):
            raise ConfigError(f"[{table}] must be a table")
        out[table][key] = value
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v) or math.isnan(v):
            raise ConfigError(f"cannot write non-finite value {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def dump_toml(data: Mapping[str, Mapping[str, Any]]) -> str:
    """Write a two-level dict (tables of scalars, plus arrays of tables) as TOML text."""
    lines = []
    for table, entries in data.items():
        scalars = {k: v for k, v in entries.items() if not (isinstance(v, list) and v and isinstance(v[0], dict))}
        arrays = {k: v for k, v in entries.items() if k not in scalars}
        lines.append(f"[{table}]")
        for k, v in scalars.items():
            if isinstance(v, list) and not v:
                continue  # empty array of tables (e.g. no pins)
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
        for k, items in arrays.items():
            for item in items:
                lines.append(f"[[{table}.{k}]]")
                for kk, vv in item.items():
                    lines.append(f"{kk} = {_toml_value(vv)}")
                lines.append("")
    return "\n".join(lines)


def reference_table() -> list[tuple[str, Any, str, str]]:
    """(dotted key, default, unit, meaning) for every config key: the source of the README's reference."""
    rows = []
    for table, cls in _SECTIONS.items():
        for key, f in _keys(cls).items():
            default = f.default if f.default is not dataclasses.MISSING else None
            name = f"{table}.{key}" if table != "adhesion" or key != "pins" else "adhesion.pins"
            rows.append((name, default, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    for key, f in _keys(Pin).items():
        rows.append((f"adhesion.pins[].{key}", f.default, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows


def template_toml() -> str:
    """A commented config: every key at its default with its meaning and unit (``mpfield config
    template``); keys without a fixed default are commented out, and a commented example pin shows
    ``[[adhesion.pins]]``. Loading it gives the defaults (``Config.from_dict({})``)."""
    rows = {name: (unit, doc) for name, _, unit, doc in reference_table()}
    defaults = {name: d for name, d, _, _ in reference_table()}
    lines = ["# mpfield config: every key at its default (mpfield config template).",
             "# Run it with: mpfield run config.toml [--set table.key=value ...] [-o out.h5]",
             "# Units: lengths in lattice sites, times in time units, energies in energy units (docs/model.md).",
             ""]
    for table, cls in _SECTIONS.items():
        lines.append(f"[{table}]")
        for key in _keys(cls):
            name = f"{table}.{key}"
            unit, doc = rows.get(name, ("", ""))
            note = f"# {doc}" + (f" [{unit}]" if unit and unit not in ("-", "1") else "")
            if table == "adhesion" and key == "pins":
                continue
            if defaults.get(name) is not None:
                lines.append(f"{key} = {_toml_value(defaults[name])}    {note}")
            else:                   # derived from other keys (the meaning says how) or unset
                lines.append(f"# {key} =    {note}")
        lines.append("")
        if table == "adhesion":
            lines += ["# A protocol pin holds omega_ij of one pair at a set value for a while (repeatable):",
                      "# [[adhesion.pins]]"]
            for key, f in _keys(Pin).items():
                unit, doc = rows.get(f"adhesion.pins[].{key}", ("", ""))
                example = {"cells": "[9, 10]", "omega": "-3.0", "start": "0.0", "end": "50.0"}.get(key, "...")
                lines.append(f"# {key} = {example}    # {doc}" + (f" [{unit}]" if unit and unit != "-" else ""))
            lines.append("")
    return "\n".join(lines)
