"""The initial state of ``[init] from``: a run that starts from another run's checkpoint or trajectory frame.

:func:`initial_state` reads the source (HDF5, through :mod:`mpfield.io`), checks that it suits the
config (cell count, domain) and keeps its boxes or cuts its fields into boxes for the config's box mode;
it returns the state for :meth:`~mpfield.engine.simulation.Simulation.from_state` and the provenance
attributes of the output. Without ``[init] from`` the engine builds the hexagonal tissue itself
(:mod:`mpfield.engine.initial`). Lengths in sites.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .config import Config
from .engine.state import rng_to_array
from .errors import ConfigError, SchemaError
from .io import schema as S
from .io.checkpoint import read_checkpoint
from .io.schema import sha256
from .io.trajectory import open_trajectory

logger = logging.getLogger(__name__)


def _keeps_boxes(cfg: Config, src_cfg: Config | None, shape: np.ndarray) -> bool:
    """Whether the source's boxes are used as they are: every box B x B for a fixed box.size = B;
    for adaptive boxes, a source run with adaptive boxes and the same [box] settings."""
    live = ~np.all(shape == 0, axis=1)                # removed cells (0 x 0) stay as they are
    if not cfg.box.auto:
        return bool(np.all(shape[live] == cfg.box.size))
    return src_cfg is not None and src_cfg.box == cfg.box and bool(np.all(shape <= np.array(cfg.box_limits)))


def _rebox(phi, origin, shape, cfg: Config, key: str):
    """The source's fields on the lattice, cut into boxes for ``cfg``'s box mode around the same
    centres of mass (values move unchanged, nothing is interpolated): fixed ``box.size`` boxes
    centred on each cell, or adaptive boxes fitted to each cell as
    :meth:`~mpfield.engine.simulation.Simulation.set_fields` fits them. Origins stay the images
    nearest the source's, so unwrapped positions continue. ConfigError when a box cuts off phi
    above box.leak."""
    from .engine import boxes
    d = cfg.domain
    full = boxes.to_lattice(phi, origin, d.Lx, d.Ly, shape)
    gone = np.all(shape == 0, axis=1)                 # removed cells stay removed: 0 x 0 at their origin
    return boxes.rebox(full, boxes.box_centres(phi, origin, shape), origin, gone, cfg.box, cfg.box_limits,
                       key=key, source_shape=shape)


def state_digest(phi, origin, shape, pairs, omega) -> str:
    """sha256 of a source state as read: phi and omega as little-endian float64, origin, shape and pairs
    as little-endian int64, each with its shape, in that order (``[init] sha256``)."""
    import hashlib
    h = hashlib.sha256()
    for x, dt in ((phi, "<f8"), (origin, "<i8"), (shape, "<i8"), (pairs, "<i8"), (omega, "<f8")):
        a = np.ascontiguousarray(np.asarray(x, dtype=dt))
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _read_source(cfg: Config, base_dir: Path) -> dict:
    """The state ``[init] from`` names, as read (before any re-boxing), with its provenance: ``phi``,
    ``origin``, ``shape``, ``pairs``, ``omega``, ``src`` (absolute path), ``kind``, ``frame`` (-1 for a
    checkpoint), ``src_text`` (its config), ``L`` (its lattice), ``src_cfg`` (None if unreadable),
    ``sha256`` (:func:`state_digest`). ConfigError for a missing, damaged or foreign source, a bad frame,
    or a state whose digest is not ``[init] sha256``."""
    src = Path(cfg.init.from_).expanduser()
    if not src.is_absolute():
        src = base_dir / src
    src = src.resolve()
    key = f"[init] from = {cfg.init.from_!r}"
    if not src.exists():
        raise ConfigError(f"{key} is invalid: file not found ({src})")
    from .io.h5safe import classify
    kind, why = classify(src)             # bounded: a truncated source is answered, not waited on
    if kind in ("damaged", "foreign"):
        raise ConfigError(f"{key} is invalid: {why}")
    fmt = {"checkpoint": S.CHECKPOINT_FORMAT, "trajectory": S.TRAJECTORY_FORMAT}.get(kind)
    if fmt == S.CHECKPOINT_FORMAT:
        if cfg.init.frame is not None:
            raise ConfigError(f"[init] frame = {cfg.init.frame!r} is invalid: {src.name} is a checkpoint "
                              "(one state, no frames); remove [init] frame")
        ck = read_checkpoint(src)
        st = ck.state
        phi, origin, pairs, omega = st["phi"], st["origin"], st["pairs"], st["omega"]
        shape = st.get("shape")
        if shape is None:                    # schema 1: every box the size of its slice
            shape = np.tile(np.array(np.shape(phi)[1:], np.int64), (np.shape(phi)[0], 1))
        src_text, frame, kind = ck.config_text, -1, "checkpoint"
        src_cfg = Config.from_toml_text(src_text, source=str(src))
        L = (src_cfg.domain.Lx, src_cfg.domain.Ly)
        final = _run_finished(src.with_name(src.name.replace(".ckpt.h5", ".h5"))) if src.name.endswith(".ckpt.h5") \
            else True
    elif fmt == S.TRAJECTORY_FORMAT:
        try:
            tr = open_trajectory(src)
        except SchemaError as e:
            raise ConfigError(f"{key} is invalid: {e}") from None
        with tr:
            ff = tr.field_frames
            if not len(ff):
                raise ConfigError(f"{key} is invalid: {src.name} stores no fields (output.fields_every = 0)")
            frame = int(ff[-1]) if cfg.init.frame is None else int(cfg.init.frame)
            if frame < 0:
                frame += tr.n_frames
            if frame not in set(ff.tolist()):
                raise ConfigError(f"[init] frame = {cfg.init.frame!r} is invalid: {src.name} has fields at "
                                  f"frames {ff.tolist()[:12]}{' ...' if len(ff) > 12 else ''}")
            phi, origin, shape = tr.box_fields(frame)
            pairs, omega = tr.neighbours(frame)
            pin_pairs, _ = tr.pins_at(frame)
            if len(pin_pairs):
                logger.warning("[init] from %s frame %d: %d pins were active there; their pairs carry the "
                               "pinned omega as their starting value", src.name, frame, len(pin_pairs))
            src_text, kind = tr.config_text, "trajectory"
            L = (tr.Lx, tr.Ly)
            final = tr.run_state == S.STATUS_COMPLETE
            try:
                src_cfg = tr.config
            except ConfigError:
                src_cfg = None
    else:
        raise ConfigError(f"{key} is invalid: {src.name} is neither an mpfield trajectory nor a checkpoint")
    digest = state_digest(phi, origin, shape, pairs, omega)
    if cfg.init.sha256 is not None and digest != cfg.init.sha256:
        where = f"frame {frame}" if kind == "trajectory" else "its state"
        raise ConfigError(f"{key}: {where} of {src} has changed since this config was written ([init] sha256 = "
                          f"{cfg.init.sha256[:12]}..., the file now gives {digest[:12]}...; it was rerun or "
                          f"extended into?): remove [init] sha256 to start from the file as it is now, or "
                          f"restore the source")
    return {"phi": phi, "origin": origin, "shape": shape, "pairs": pairs, "omega": omega, "src": src,
            "kind": kind, "frame": frame, "src_text": src_text, "L": L, "src_cfg": src_cfg, "sha256": digest,
            "key": key, "final": final}


def _run_finished(traj: Path) -> bool:
    """Whether the run a checkpoint belongs to is complete (no trajectory beside it: taken as final)."""
    if not traj.exists():
        return True
    try:
        with open_trajectory(traj) as tr:
            return tr.run_state == S.STATUS_COMPLETE
    except (SchemaError, OSError, KeyError):
        return False


def source_pins(cfg: Config, base_dir: Path) -> dict | None:
    """The dotted keys that pin ``[init] from`` to the state it names now: ``init.sha256`` and, for a
    trajectory, ``init.frame`` (the frame read). A config with them starts from that state or not at
    all (:func:`initial_state` refuses a changed source). None while the source run is not complete
    (still running or interrupted: its state now is not the one it will end with)."""
    r = _read_source(cfg, base_dir)
    if not r["final"]:
        return None
    pins = {"init.sha256": r["sha256"]}
    if r["kind"] == "trajectory":
        pins["init.frame"] = r["frame"]
    return pins


def initial_state(cfg: Config, base_dir: Path) -> tuple[dict, dict]:
    """State dict (for Simulation.from_state) and provenance attrs of ``[init] from``.

    From a checkpoint: its phi, origin, pairs and OU omega, exactly. From a trajectory: the frame's
    stored float32 fields and origins, its geometric pairs and their omega as stored (pins applied).
    The clock restarts at step 0 and the generator at ``run.seed``. The boxes are kept when they
    suit the config's box mode (:func:`_keeps_boxes`), else the fields are re-boxed for it
    (:func:`_rebox`): fixed into adaptive boxes and back, or between box sizes. With ``[init] sha256``
    the state read must have that digest (:func:`state_digest`); the attrs carry the digest and the
    frame read, which the run writes into its stored config (:func:`source_pins`).
    """
    r = _read_source(cfg, base_dir)
    phi, origin, shape, pairs, omega = r["phi"], r["origin"], r["shape"], r["pairs"], r["omega"]
    src, key, L, src_cfg = r["src"], r["key"], r["L"], r["src_cfg"]
    n, d = cfg.n_cells, cfg.domain
    if phi.shape[0] != n or L != (d.Lx, d.Ly):
        raise ConfigError(f"{key} is invalid: the source has {phi.shape[0]} cells on {L[0]} x {L[1]}; "
                          f"this config needs {n} cells on {d.Lx} x {d.Ly}")
    shape = np.asarray(shape, np.int64).reshape(n, 2)
    if not _keeps_boxes(cfg, src_cfg, shape):
        phi, origin, shape = _rebox(np.asarray(phi, np.float64), np.asarray(origin, np.int64), shape, cfg, key)
    elif not cfg.box.auto:
        phi = np.asarray(phi)[:, :cfg.box.size, :cfg.box.size]     # an adaptive buffer's headroom (zeros)
    removed = set(np.flatnonzero(np.all(shape == 0, axis=1)).tolist())
    for pin in cfg.adhesion.pins:          # pins of this config on a cell the source had already extruded
        gone = [i for i in pin.cells if i in removed]
        if gone:
            logger.warning("%s: the pin on cells %s has no effect: cell %d was extruded in %s",
                           key, list(pin.cells), gone[0], src.name)
    state = {"phi": np.asarray(phi, np.float64), "shape": shape, "origin": np.asarray(origin, np.int64),
             "pairs": np.asarray(pairs, np.int64).reshape(-1, 2), "omega": np.asarray(omega, np.float64),
             "step": np.int64(0), "t": np.float64(-cfg.time.equilibrate),
             "rng": rng_to_array(np.random.default_rng(cfg.run.seed))}
    attrs = {S.A_INIT_FROM: str(src), S.A_INIT_KIND: r["kind"], S.A_INIT_FRAME: r["frame"],
             S.A_INIT_SHA: sha256(r["src_text"]), S.A_INIT_STATE_SHA: r["sha256"]}
    return state, attrs
