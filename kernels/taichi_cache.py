"""Taichi's offline kernel cache: the lock file a killed process leaves behind is removed.

Taichi guards the cache folder's index with a lock file, ``ticache.lock``, created exclusively when
a process reads the index (at its first kernel compile) or writes it (at exit) and removed right
after. A process killed in between leaves the file behind, and every later process then finds the
cache locked for good: it compiles every kernel again, writes none and warns on stderr. The file
names no owner, so the epdem processes keep their own record of who is alive: each holds a shared
lock (flock) on ``epdem-users.lock`` in the same folder for as long as it runs, which the system
releases when the process ends, however it ends. A process that is the only holder knows that no
other epdem process can be inside Taichi's lock, and removes a ``ticache.lock`` it finds.

A Taichi program other than epdem that uses the same folder is not seen; it holds the lock only
while it reads or writes the index. epdem's folder is its own (epdem.kernels.runtime.cache_folder)
unless EPDEM_TAICHI_CACHE names a shared one.
"""
from __future__ import annotations

import os

try:
    import fcntl
except ImportError:  # not POSIX: nothing is done
    fcntl = None

TAICHI_LOCK = "ticache.lock"
USERS = "epdem-users.lock"
_held = []  # the descriptors of the users' files this process holds (open until it ends)


def join(cache_dir: str) -> bool:
    """Hold a shared lock on the folder's users' file for the rest of this process, first removing
    Taichi's lock file if no other epdem process holds one. Returns whether it removed the file.
    A folder where the users' file cannot be created or locked is left as it is."""
    if fcntl is None:
        return False
    try:
        os.makedirs(cache_dir, exist_ok=True)
        fd = os.open(os.path.join(cache_dir, USERS), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        alone = True
    except BlockingIOError:  # another epdem process uses the folder: a lock file there may be its own
        alone = False
    except OSError:
        os.close(fd)
        return False
    removed = alone and _remove(os.path.join(cache_dir, TAICHI_LOCK))
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)
    except OSError:
        os.close(fd)
        return removed
    _held.append(fd)
    return removed


def _remove(path: str) -> bool:
    try:
        os.remove(path)
    except OSError:
        return False
    return True
