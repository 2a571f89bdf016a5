"""Atomic file writes: write to a temporary name in the target folder, then rename.

A reader never sees a half-written file, and an interrupted write leaves nothing behind
(docs/architecture.md#output-directory). :func:`safe_replace_target` is the one check every
atomic write makes before the rename: it never replaces anything but a regular file (no device
such as ``/dev/null``, FIFO, socket, directory or symbolic link), and an existing file only with
``force``.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .config import ConfigError


def safe_replace_target(path: str | Path, force: bool) -> Path:
    """Check that an atomic write may rename a new file onto ``path``; return ``path``.

    Raises :class:`ConfigError` when ``path`` exists and is not a regular file (a symbolic
    link, dangling or not, counts as not regular), or when it is a regular file and ``force``
    is false.
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return path
    if stat.S_ISLNK(st.st_mode):
        raise ConfigError(path, None, "is a symbolic link; refusing to replace it (give the "
                          "path of a regular file or a new name)")
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(path, None, "is a directory; give a file name")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(path, None, "is not a regular file (device, FIFO or socket); "
                          "refusing to replace it")
    if not force:
        raise ConfigError(path, None, "file exists; use --force to overwrite it")
    return path


def check_writable(path: str | Path) -> None:
    """Raise the OSError that writing ``path`` would meet (read-only file system, permission
    denied, a file where a folder should be) before any work is done: checked on the nearest
    existing folder above ``path``."""
    d = Path(os.path.abspath(path)).parent
    while not d.exists() and d != d.parent:
        d = d.parent
    if not d.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(d))
    if os.statvfs(d).f_flag & os.ST_RDONLY:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(d))
    if not os.access(d, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(d))


def write_atomic(path: str | Path, write: Callable[[Path], None], force: bool = False
                 ) -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``.

    ``path`` must pass :func:`safe_replace_target` (checked before and again just before the
    rename); ``force`` allows replacing an existing regular file.
    """
    path = safe_replace_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        safe_replace_target(path, force)
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return path


def to_netcdf_local(ds, path: Path, **kwargs: Any) -> None:
    """``ds.to_netcdf(path)`` with a lock of this process.

    While a dask.distributed client is the default scheduler (a campaign's cluster is open),
    xarray guards every netCDF write with a *distributed* lock: several round trips to the
    scheduler per variable, ~1 s for a campaign's trajectories. A file written by one process
    from in-memory arrays needs no such lock, so the write runs under dask's synchronous
    scheduler, for which xarray takes a lock of this process; the file is the same.
    """
    import dask

    with dask.config.set(scheduler="synchronous"):
        ds.to_netcdf(path, **kwargs)


def write_netcdf_atomic(ds, path: str | Path, force: bool = False) -> Path:
    """Write an xarray Dataset as netCDF (scipy engine, netCDF3: no extra dependency)."""
    return write_atomic(path, lambda p: to_netcdf_local(ds, p, engine="scipy"), force=force)
