"""Opening HDF5 files that may be truncated, damaged or not ours, with a bounded wait.

HDF5 in SWMR-read mode retries every metadata read whose checksum fails (100 attempts, with
back-off, nested), so a truncated or damaged file can keep a reader waiting for many minutes.
:func:`open_read` first compares the file's size with the end-of-file address its superblock
records (a file cut short by a full disk or a killed copy is smaller), then opens with few retries
(:data:`READ_ATTEMPTS`), and turns every failure into one :class:`~mpfield.errors.SchemaError` line.
:func:`classify` tells an mpfield trajectory or checkpoint from a foreign or damaged file, so that
``--resume`` and ``--force`` never overwrite a file that is not a run's own.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import logging
import os
import time
from pathlib import Path

import h5py

from ..errors import SchemaError
from . import schema as S

logger = logging.getLogger(__name__)

SIGNATURE = b"\x89HDF\r\n\x1a\n"
READ_ATTEMPTS = 8        # metadata read attempts in SWMR mode (HDF5's default is 100; a live
                         # writer's partial update resolves in one or two)

_set_attempts = None


def _attempts_setter():
    """``H5Pset_metadata_read_attempts`` of the libhdf5 h5py uses (h5py does not wrap it), or None."""
    global _set_attempts
    if _set_attempts is None:
        _set_attempts = False
        here = os.path.dirname(h5py.__file__)
        for lib in sorted(glob.glob(os.path.join(here, "..", "h5py.libs", "libhdf5-*.so*"))
                          + glob.glob(os.path.join(here, ".dylibs", "libhdf5*.dylib"))):
            try:
                fn = ctypes.CDLL(lib).H5Pset_metadata_read_attempts
            except (OSError, AttributeError):
                continue
            fn.argtypes, fn.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
            _set_attempts = fn
            break
        if not _set_attempts:
            try:        # an h5py linked against a system libhdf5: its symbols are in the process
                fn = ctypes.CDLL(None).H5Pset_metadata_read_attempts
                fn.argtypes, fn.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
                _set_attempts = fn
            except (OSError, AttributeError):
                logger.debug("H5Pset_metadata_read_attempts not found: SWMR reads keep HDF5's retries")
    return _set_attempts or None


def superblock(path) -> tuple[int, int] | None:
    """(superblock version, end-of-file address it records) of an HDF5 file, or None when the
    file does not start with the HDF5 signature (at 0 or a user-block offset 512 * 2^k)."""
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            base = 0
            while base + 8 <= size:
                fh.seek(base)
                if fh.read(8) == SIGNATURE:
                    break
                base = 512 if base == 0 else 2 * base
            else:
                return None
            head = fh.read(64)
    except OSError:
        return None
    if len(head) < 4:
        return None
    ver = head[0]
    if ver in (0, 1):
        so = head[5]
        eof_at = (16 if ver == 0 else 20) + 2 * so   # base, free-space and EOF addresses follow
    elif ver in (2, 3):
        so = head[1]
        eof_at = 4 + 2 * so                      # after version, sizes, flags: base, extension, EOF
    else:
        return ver, -1
    if so not in (2, 4, 8) or len(head) < eof_at + so:
        return ver, -1
    return ver, base + int.from_bytes(head[eof_at:eof_at + so], "little")


def truncation(path) -> str | None:
    """A sentence saying how ``path`` is cut short (size below the EOF its superblock records), or None.

    A file in paged file space (:data:`mpfield.io.schema.FILE_SPACE`) records an EOF at a page end; a
    writer stopped by a file-size limit can leave it short of that by less than a page that was never
    written (the limit refused HDF5's extension of the file to a whole page): that is not a cut when no
    dataset's data lies beyond the bytes present (:func:`_data_within`). Bytes read past the end are
    zeros to a SWMR reader, and a chunk of zeros passes its Fletcher-32 check, so anything else is."""
    sb = superblock(path)
    if sb is None or sb[1] < 0:
        return None
    size = os.path.getsize(path)
    if size < sb[1] and not (sb[1] % S.PAGE == 0 and sb[1] - size < S.PAGE and _data_within(path, size)):
        return (f"truncated: {size} bytes of the {sb[1]} its HDF5 header records "
                f"({100 * size / sb[1]:.0f} %; a full disk or an interrupted copy?)")
    return None


def _data_within(path, size: int) -> bool:
    """Whether ``path`` is in paged file space and every chunk and contiguous dataset of it ends
    within its first ``size`` bytes (False when that cannot be read)."""
    try:
        f = _open_swmr(path)
    except Exception:
        return False
    end = 0

    def chunk(info):
        nonlocal end
        end = max(end, info.byte_offset + info.size)

    def visit(name, obj):
        nonlocal end
        if not isinstance(obj, h5py.Dataset):
            return
        if obj.chunks is None:
            off = obj.id.get_offset()
            if off is not None:
                end = max(end, off + obj.id.get_storage_size())
        elif hasattr(obj.id, "chunk_iter"):
            obj.id.chunk_iter(chunk)
        else:                                   # HDF5 before 1.12.3: one lookup per chunk
            for i in range(obj.id.get_num_chunks()):
                chunk(obj.id.get_chunk_info(i))
    try:
        if f.id.get_create_plist().get_file_space_strategy()[0] != h5py.h5f.FSPACE_STRATEGY_PAGE:
            return False
        f.visititems(visit)
        return end <= size
    except Exception:
        return False
    finally:
        f.close()


def _open_swmr(path) -> h5py.File:
    """``path`` opened read-only for SWMR reading, with at most :data:`READ_ATTEMPTS` metadata reads."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    setter = _attempts_setter()
    if setter is not None:
        setter(fapl.id, READ_ATTEMPTS)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl)
    return h5py.File(fid)


def open_read(path, *, swmr: bool = True) -> h5py.File:
    """Open ``path`` read-only within seconds: SchemaError (one line) if it is not HDF5, truncated or
    damaged, FileNotFoundError if it is absent. ``swmr`` also opens a file whose writer is running or
    was killed (HDF5 keeps its "open for writing" flag)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if superblock(path) is None:
        raise SchemaError(f"{path}: not an HDF5 file")
    cut = truncation(path)
    for _ in range(3):          # a live writer's flush may briefly show a header ahead of the data
        if cut is None:
            break
        time.sleep(0.2)
        cut = truncation(path)
    if cut is not None:
        raise SchemaError(f"{path}: {cut}; its frames cannot be read")
    try:
        if not swmr:
            return h5py.File(path, "r")
        return _open_swmr(path)
    except (OSError, RuntimeError, ValueError, KeyError) as e:
        raise SchemaError(f"{path}: damaged HDF5 file ({_short(e)})") from None


def _short(e: BaseException) -> str:
    return " ".join(str(e).split())[:200]


def classify(path) -> tuple[str, str]:
    """What ``path`` is: ``("absent", "")``, ``("trajectory", "")``, ``("checkpoint", "")``,
    ``("foreign", why)`` (not HDF5, or HDF5 without mpfield's format attribute) or
    ``("damaged", why)`` (HDF5 that cannot be read: truncated, bad metadata)."""
    path = Path(path)
    if not path.exists():
        return "absent", ""
    if not path.is_file():
        return "foreign", "not a regular file"
    if superblock(path) is None:
        return "foreign", "not an HDF5 file"
    try:
        f = open_read(path)
    except SchemaError as e:
        return "damaged", str(e).split(": ", 1)[-1]
    try:
        fmt = f.attrs.get(S.A_FORMAT)
    except (OSError, RuntimeError, KeyError) as e:
        return "damaged", f"unreadable attributes ({_short(e)})"
    finally:
        f.close()
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    if fmt == S.TRAJECTORY_FORMAT:
        return "trajectory", ""
    if fmt == S.CHECKPOINT_FORMAT:
        return "checkpoint", ""
    return "foreign", f"an HDF5 file without mpfield's format attribute (format = {fmt!r})"


def is_write_failure(e: BaseException) -> bool:
    """True for an error of writing a file: an OSError, or h5py's RuntimeError of a failed flush
    (``file write failed ... errno = 28``)."""
    if isinstance(e, OSError):
        return True
    msg = str(e)
    return isinstance(e, RuntimeError) and any(k in msg for k in ("write failed", "errno =", "unable to extend file"))


def discard(f: h5py.File) -> None:
    """Close ``f`` after a failed write without writing to it again and without raising.

    HDF5 flushes its caches on close; after a full disk or a file-size limit that flush fails again,
    and closing such a file (or leaving it to the interpreter's exit) crashed with a segmentation
    fault. The file's descriptor is first pointed at /dev/null, so that HDF5's last writes go
    nowhere: the file on disk keeps what was flushed before the failure.
    """
    try:
        if not f.id.valid:
            return
        name = f.filename                      # never touch f's properties after a failed close
        try:
            fd = f.id.get_vfd_handle()
            # HDF5's last writes succeed there; its final truncate fails (EINVAL), which is logged
            # (a memory file would not do: a file-size limit applies to it as well)
            nul = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(nul, fd)
            finally:
                os.close(nul)
        except Exception as e:                 # not the sec2 driver: close as it is
            logger.debug("no descriptor to detach from %s: %s", name, e)
        f.close()
    except Exception as e:
        logger.debug("closing a file after a write failure: %s", " ".join(str(e).split())[:200])


@contextlib.contextmanager
def writing(path, mode: str = "w", **kwargs):
    """``h5py.File(path, mode, **kwargs)`` as a context that, when its body fails with a write
    failure (:func:`is_write_failure`: a full disk, a file-size limit), closes the file with
    :func:`discard` instead of a normal close (which could crash); other errors close it normally."""
    f = h5py.File(path, mode, **kwargs)
    try:
        yield f
    except BaseException as e:
        close_after_error(f, e)
        raise
    f.close()


def close_after_error(f: h5py.File, e: BaseException) -> None:
    """Close ``f`` after ``e``: with :func:`discard` when ``e`` is a write failure (a normal close
    could crash then), normally otherwise."""
    if isinstance(e, (OSError, RuntimeError)) and is_write_failure(e):
        discard(f)
    else:
        f.close()


def read_dataset(ds, sel, path):
    """``ds[sel]``; SchemaError naming the dataset when HDF5 cannot read it (a damaged chunk)."""
    try:
        return ds[sel]
    except (OSError, RuntimeError) as e:
        raise SchemaError(f"{path}: dataset {getattr(ds, 'name', '?')} is damaged and was not read "
                          f"({' '.join(str(e).split())[:160]})") from None
