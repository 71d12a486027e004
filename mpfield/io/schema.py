"""The HDF5 layout of trajectories and checkpoints: the one place that spells names, units and axes.

Everything else in mpfield refers to the constants and :data:`FRAME_DATASETS` defined here; change
the layout only here, bump :data:`SCHEMA_VERSION` and update ``docs/output.md``.

A trajectory has one *frame group* at the root (the measurement, t >= 0) and optionally a second
one under ``equilibration/`` (frames at negative times, ``[output] equilibration_frames = true``).
Both hold the same datasets (:data:`FRAME_DATASETS`), each growing along axis 0 with one of four
counters (:data:`COUNTERS`):

- ``frames``  F: one row per frame (``offsets`` datasets have F + 1 rows),
- ``pairs``   P: one row per geometric neighbour pair, summed over frames (CSR),
- ``pins``    Q: one row per active pin, summed over frames (CSR),
- ``fields``  K: one row per frame with stored fields.

Box fields of different sizes (adaptive boxes, ``box.size = "auto"``) share one zero-padded dataset
``fields/phi`` (K, N, X, Y) whose last two axes grow to the largest box side stored so far; each
field frame stores every cell's sides in ``fields/shape`` (K, N, 2), and cell i's box of frame k is
``phi[k, i, :sx, :sy]`` (zero outside).

A cell removed from the tissue (``cells.on_collapse = "extrude"``) keeps its index: from its removal
on its ``com`` and ``area`` are NaN, ``alive`` (F, N) is 0 for it, its box is 0 x 0 and it is in no
pair. The removals themselves are the root group ``events/extrusions`` (:data:`EVENT_DATASETS`,
counters :data:`EVENT_COUNTERS`), one row per removal with the removed cell's neighbours as CSR.
Version history: docs/output.md.
"""

from __future__ import annotations

import hashlib

from dataclasses import dataclass

SCHEMA_VERSION = 3
READABLE_SCHEMAS = (1, 2, 3)      # 1: square boxes of one size, no fields/shape (read as B x B);
                                  # 1, 2: no alive, no events/extrusions (every cell alive, none removed)
TRAJECTORY_FORMAT = "mpfield-trajectory"
CHECKPOINT_FORMAT = "mpfield-checkpoint"

# ---- root of a trajectory ---------------------------------------------------------------------
STATUS = "status"                 # fixed-size string dataset, updated in place (SWMR-safe)
STATUS_LEN = 1024                 # bytes; longer messages are cut
STATUS_RUNNING = "running"
STATUS_COMPLETE = "complete"
STATUS_FAILED = "failed"          # written as "failed: <reason>"
RUN_INTERRUPTED = "interrupted"   # reported by readers for "running" with no live lock holder

EQUILIBRATION = "equilibration"   # name of the optional frame group of negative-time frames
MAIN = ""                         # the measurement frame group is the root

# root attributes
A_FORMAT = "format"
A_SCHEMA = "schema_version"
A_VERSION = "mpfield_version"
A_CONFIG = "config"               # resolved TOML text without output.path
A_CONFIG_SHA = "config_sha256"
A_SEED = "seed"
A_COMMAND = "command"
A_CREATED = "created"
A_CPU = "cpu_model"
A_N_CELLS = "n_cells"
A_BOX = "box_size"                # "auto" or the fixed side B (an int)
A_LX = "Lx"
A_LY = "Ly"
A_DT = "dt"
A_EQ_FRAMES = "equilibration_frames"
A_RESUMED = "resumed"             # ISO timestamps of every resume, oldest first
A_RESUMED_STEPS = "resumed_steps"  # the step each resume started from, one line per A_RESUMED line
A_INIT_FROM = "init_from"         # absolute path of the [init] from source ("" when none)
A_INIT_KIND = "init_kind"         # "trajectory" / "checkpoint" / ""
A_INIT_FRAME = "init_frame"       # frame index of the source (-1 for a checkpoint or none)
A_INIT_SHA = "init_config_sha256"  # sha256 of the source's config text ("" when none)
A_INIT_STATE_SHA = "init_state_sha256"  # sha256 of the state read from the source ([init] sha256; "" when none)
VERSION_ATTRS = ("python_version", "numpy_version", "numba_version", "h5py_version", "hdf5_version")
STACK_ATTRS = (A_VERSION, A_CPU) + VERSION_ATTRS   # a resume on a different stack warns

ENERGY_TERMS = ("ch", "area", "rep", "adh", "total")
C_FRAMES, C_PAIRS, C_PINS, C_FIELDS = "frames", "pairs", "pins", "fields"
COUNTERS = (C_FRAMES, C_PAIRS, C_PINS, C_FIELDS)

# attributes of every dataset (and of the groups that are not frame groups)
A_UNITS = "units"
A_AXES = "axes"

# ---- datasets of a frame group (their specs: FRAME_DATASETS below) ---------------------------
TIME, STEP, COM, AREA = "time", "step", "com", "area"
ALIVE_DATASET = "alive"           # absent in schemas 1 and 2 (every cell alive)
NEIGHBOURS, PINS = "neighbours", "pins"             # CSR groups of offsets, pairs, omega
OFFSETS, PAIRS, OMEGA = "offsets", "pairs", "omega"
FIELDS_FRAME, FIELDS_ORIGIN, FIELDS_PHI = "fields/frame", "fields/origin", "fields/phi"
SHAPE_DATASET = "fields/shape"    # absent in schema 1 (every box B x B, B = the box_size attribute)


def csr_path(csr: str, part: str) -> str:
    """Path of ``part`` (:data:`OFFSETS`, :data:`PAIRS`, :data:`OMEGA`) of the CSR group ``csr``
    (:data:`NEIGHBOURS` or :data:`PINS`) inside a frame group: ``neighbours/pairs``."""
    return f"{csr}/{part}"


def energy_path(term: str) -> str:
    """Path of the free-energy term ``term`` (one of :data:`ENERGY_TERMS`) inside a frame group."""
    return f"energy/{term}"


@dataclass(frozen=True)
class DatasetSpec:
    """One resizable dataset of a frame group.

    name: path inside the group; counter: which of :data:`COUNTERS` sizes axis 0 (``offsets``
    datasets have counter + 1 rows); dtype; inner: shape after axis 0, with ``"N"`` (cells) and
    ``"X"``, ``"Y"`` (box sides: axes that start at 0 and grow to the largest side written, chunked
    by the chunk side given at creation) as symbols; units and axes: the attributes written on the
    dataset.
    """
    name: str
    counter: str
    dtype: str
    inner: tuple
    units: str
    axes: str
    compress: bool = False
    plus_one: bool = False

    @property
    def grows(self) -> bool:
        """True when axes after 0 grow too (the box sides of ``fields/phi``)."""
        return any(s in ("X", "Y") for s in self.inner)

    def shape_after_0(self, n_cells: int) -> tuple[int, ...]:
        """Shape after axis 0 at creation (box axes empty)."""
        return tuple({"N": n_cells, "X": 0, "Y": 0}.get(s, s) for s in self.inner)

    def maxshape_after_0(self, n_cells: int) -> tuple:
        """h5py maxshape after axis 0 (None: unlimited)."""
        return tuple({"N": n_cells, "X": None, "Y": None}.get(s, s) for s in self.inner)

    def chunks_after_0(self, n_cells: int, chunk_side: int) -> tuple[int, ...]:
        return tuple({"N": n_cells, "X": chunk_side, "Y": chunk_side}.get(s, s) for s in self.inner)


def _energy(term: str) -> DatasetSpec:
    return DatasetSpec(energy_path(term), C_FRAMES, "float64", (), "energy",
                       f"frame; free-energy term F_{term} (MODEL §2)" if term != "total" else "frame; F total")


FRAME_DATASETS: tuple[DatasetSpec, ...] = (
    DatasetSpec(TIME, C_FRAMES, "float64", (), "time", "frame; t = (step - n_equilibrate) dt"),
    DatasetSpec(STEP, C_FRAMES, "int64", (), "steps", "frame; step index since t = -equilibrate"),
    DatasetSpec(COM, C_FRAMES, "float64", ("N", 2), "sites", "frame, cell, (x, y); unwrapped centre of mass"),
    DatasetSpec(AREA, C_FRAMES, "float64", ("N",), "sites^2", "frame, cell; A_i = sum phi_i^2"),
    DatasetSpec(ALIVE_DATASET, C_FRAMES, "uint8", ("N",), "1",
                "frame, cell; 1 while the cell is in the tissue, 0 from its removal (extrusion) on"),
    *(_energy(t) for t in ENERGY_TERMS),
    DatasetSpec(csr_path(NEIGHBOURS, OFFSETS), C_FRAMES, "int64", (), "rows",
                "frame boundary; frame f's pairs are rows offsets[f]:offsets[f+1]", plus_one=True),
    DatasetSpec(csr_path(NEIGHBOURS, PAIRS), C_PAIRS, "int32", (2,), "cell index",
                "pair, (i, j) with i < j; geometric neighbours (MODEL §4), sorted per frame"),
    DatasetSpec(csr_path(NEIGHBOURS, OMEGA), C_PAIRS, "float64", (), "energy",
                "pair; omega_ij as used by the last step (pins applied), aligned with pairs"),
    DatasetSpec(csr_path(PINS, OFFSETS), C_FRAMES, "int64", (), "rows",
                "frame boundary; frame f's active pins are rows offsets[f]:offsets[f+1]", plus_one=True),
    DatasetSpec(csr_path(PINS, PAIRS), C_PINS, "int32", (2,), "cell index", "pin, (i, j) with i < j"),
    DatasetSpec(csr_path(PINS, OMEGA), C_PINS, "float64", (), "energy", "pin; pinned omega_ij"),
    DatasetSpec(FIELDS_FRAME, C_FIELDS, "int64", (), "frame index", "field frame; index into this group's frames"),
    DatasetSpec(FIELDS_ORIGIN, C_FIELDS, "int64", ("N", 2), "sites",
                "field frame, cell, (x, y); unwrapped box origin o_i (MODEL §1)"),
    DatasetSpec(SHAPE_DATASET, C_FIELDS, "int64", ("N", 2), "sites",
                "field frame, cell, (sx, sy); box sides: cell i's box is phi[k, i, :sx, :sy]"),
    DatasetSpec(FIELDS_PHI, C_FIELDS, "float32", ("N", "X", "Y"), "1",
                "field frame, cell, a (x), b (y); box fields, x-major (MODEL §1), zero-padded to the "
                "largest box side stored (0 outside each cell's fields/shape window)", compress=True),
)

# ---- events (root only, schema 3): one row per removed cell -----------------------------------
EXTRUSIONS = "events/extrusions"
C_EXTRUSIONS, C_EXTRUSION_NEIGHBOURS = "extrusions", "extrusion_neighbours"
EVENT_COUNTERS = (C_EXTRUSIONS, C_EXTRUSION_NEIGHBOURS)   # count keys at the root: the names themselves
EXTRUSION_STEP, EXTRUSION_CELL, EXTRUSION_AREA = f"{EXTRUSIONS}/step", f"{EXTRUSIONS}/cell", f"{EXTRUSIONS}/area"
EXTRUSION_OFFSETS, EXTRUSION_NEIGHBOURS = f"{EXTRUSIONS}/offsets", f"{EXTRUSIONS}/neighbours"
EXTRUSION_TIME = f"{EXTRUSIONS}/time"     # written last
EVENT_DATASETS: tuple[DatasetSpec, ...] = (
    DatasetSpec(EXTRUSION_STEP, C_EXTRUSIONS, "int64", (), "steps",
                "extrusion; steps taken when the cell was removed (the first state without it)"),
    DatasetSpec(EXTRUSION_CELL, C_EXTRUSIONS, "int32", (), "cell index", "extrusion; the removed cell"),
    DatasetSpec(EXTRUSION_AREA, C_EXTRUSIONS, "float64", (), "sites^2",
                "extrusion; its area A_i when removed (below cells.extrude_area pi R^2)"),
    DatasetSpec(EXTRUSION_OFFSETS, C_EXTRUSIONS, "int64", (), "rows",
                "extrusion boundary; extrusion e's neighbours are rows offsets[e]:offsets[e+1]", plus_one=True),
    DatasetSpec(EXTRUSION_NEIGHBOURS, C_EXTRUSION_NEIGHBOURS, "int32", (), "cell index",
                "neighbour; the removed cell's geometric neighbours in the step it was removed, sorted"),
    DatasetSpec(EXTRUSION_TIME, C_EXTRUSIONS, "float64", (), "time",
                "extrusion; t of the first state without the cell (written last)"),
)
# ---- export (mpfield export --xdmf): the HDF5 file beside the XDMF file (docs/output.md) -------
EXPORT_FORMAT = "mpfield-xdmf-export"   # its format attribute (the trajectory's attributes are copied too)
X_SOURCE = "source"              # attribute: the absolute path of the exported trajectory
X_SUFFIX = ".h5"                  # run.xdmf -> run.xdmf.h5
X_GEOMETRY = "mesh/geometry"      # ((Lx+1)(Ly+1), 2) float64: node (i, j) = row i (Ly+1) + j at (i - 1/2, j - 1/2)
X_TOPOLOGY = "mesh/topology"      # (Lx Ly, 4) int64: the quadrilateral of site (a, b) = row a Ly + b
X_TIME, X_STEP, X_FRAME = "time", "step", "frame"   # (n_steps,): t, step and trajectory frame of each step
X_STEP_GROUP = "steps"            # steps/<frame, 6 digits>/<name>: one group per exported frame
X_FIELDS = ("sum_phi", "sum_phi2", "cell_id")       # (Lx Ly,) per site: float64, float64, int32
X_CENTRES = "centres"             # steps/<frame>/centres/<name>, one row per cell:
X_CENTRE_DATA = ("xy", "cell", "area", "alive", "n_neighbours", "omega_sum")

DEFAULT_CHUNK_SIDE = 32           # box axes' chunk side when the writer is given no side

CHECKSUM = True                   # Fletcher-32 on every chunk: a damaged chunk fails to read, never reads as data
COMPRESSION = "gzip"
COMPRESSION_OPTS = 4


# A SIGKILL stops a write() between two pages of the page cache, never inside one (Linux checks
# for a fatal signal before each page it copies). Every chunk but the last of a dataset is written
# once; the last is rewritten in place at each append, with rows a checkpoint already counts. So a
# trajectory is laid out in file-space pages: HDF5 then never lets an allocation smaller than a page
# cross a page boundary, and every chunk that is rewritten (Fletcher-32 included) fits in one page,
# as do the object headers rewritten at every resize. A chunk of one row may be larger: it is written
# once. (Before 2026-12-21 the small per-frame datasets had chunks of ~32 kB; a kill inside the
# rewrite of one tore rows the checkpoint counted.) Not covered: the blocks of a dataset's chunk index
# (HDF5's extensible array) outgrow a page after some hundreds of chunks and are rewritten in place
# whenever a chunk is added; a kill inside that write can still make counted rows unreadable
# (docs/reliability.md).
PAGE = 4096
# SWMR needs the file format of HDF5 1.10 or later; "latest" as the lower bound would give each dataset
# the layout message of the HDF5 that wrote it (2.0 here), which HDF5 1.10-1.14 (h5py wheels, ParaView)
# cannot read.
LIBVER = ("v110", "latest")
FILE_SPACE = {"fs_strategy": "page", "fs_page_size": PAGE}   # h5py.File keywords of a new trajectory
FLETCHER32_BYTES = 4


def chunk_rows(spec: DatasetSpec, n_cells: int) -> int:
    """Rows per chunk along axis 0: one field frame per chunk; for the rest as many rows as fit in
    one file-space page with the checksum (:data:`PAGE`), at least one."""
    if spec.compress:
        return 1
    n = int("".join(c for c in spec.dtype if c.isdigit())) // 8      # "int64" -> 8, "uint8" -> 1
    for s in spec.shape_after_0(n_cells):
        n *= s
    return max(1, (PAGE - FLETCHER32_BYTES) // n)


def group_path(group: str, name: str) -> str:
    """Path of dataset ``name`` in frame group ``group`` ("" = root)."""
    return f"{group}/{name}" if group else name


def count_key(group: str, counter: str) -> str:
    """Key of a counter in a counts dict / checkpoint attribute, e.g. ``equilibration/frames``."""
    return f"{group}/{counter}" if group else counter


# ---- checkpoint --------------------------------------------------------------------------------
CKPT_STATE = ("phi", "shape", "origin", "pairs", "omega", "step", "t", "rng")  # datasets = Simulation.state()
CKPT_SCHEMA1_MISSING = ("shape",)   # absent in schema-1 checkpoints (every box the size of its slice)
CKPT_COUNT_PREFIX = "count:"
CKPT_DIGEST = "state_sha256"        # sha256 of the state datasets (name, dtype, shape, bytes), checked on load        # attrs "count:frames", "count:equilibration/pairs", ...


def sha256(text: str) -> str:
    """The hex sha256 of ``text`` (UTF-8): the digest stored in ``A_CONFIG_SHA`` and ``A_INIT_SHA``."""
    return hashlib.sha256(text.encode()).hexdigest()
