"""epdem.kernels.taichi_cache: Taichi's lock file is removed once no epdem process that could hold it
is alive (the other processes are real ones, started here)."""
import signal
import subprocess
import sys

from epdem.kernels import taichi_cache

JOIN_AND_WAIT = """
import sys
from epdem.kernels import taichi_cache
taichi_cache.join(sys.argv[1])
print("joined", flush=True)
sys.stdin.read()
"""


def test_a_lock_file_no_live_process_can_hold_is_removed(tmp_path):
    lock = tmp_path / taichi_cache.TAICHI_LOCK
    lock.touch()
    assert taichi_cache.join(str(tmp_path))
    assert not lock.exists()
    assert not taichi_cache.join(str(tmp_path))  # nothing left to remove


def joined_by_a_process_of_its_own(folder) -> bool:
    """taichi_cache.join(folder) in a new process that ends right after (this one keeps its own)."""
    code = "import sys\nfrom epdem.kernels import taichi_cache\nprint(taichi_cache.join(sys.argv[1]))"
    out = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True, check=True)
    return out.stdout.strip() == "True"


def test_the_lock_file_is_kept_while_another_epdem_process_runs_and_removed_once_it_is_killed(tmp_path):
    other = subprocess.Popen([sys.executable, "-c", JOIN_AND_WAIT, str(tmp_path)], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    lock = tmp_path / taichi_cache.TAICHI_LOCK
    try:
        assert other.stdout.readline().strip() == "joined"
        lock.touch()
        assert not joined_by_a_process_of_its_own(tmp_path) and lock.exists()
    finally:
        other.send_signal(signal.SIGKILL)
        other.wait()
    assert joined_by_a_process_of_its_own(tmp_path) and not lock.exists()
