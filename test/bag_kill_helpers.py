"""A recording cut short by a real ``kill -9`` (for test_bag_runinfo.py and test_ros2_bag.py)."""
import os
import signal
import subprocess
import sys
import time

CHUNK = 64 * 1024          # twin_runtime.bag.recorder.CHUNK_SIZE


def _wait_for(proc, cond, timeout_s):
    """Wait (on the process, not a sleep) until ``cond()`` holds; False if the process ended or the
    deadline passed first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        try:
            proc.wait(timeout=0.02)
            return cond()
        except subprocess.TimeoutExpired:
            continue
    return False


def killed_recording(bag, chunks: int = 3, env=None):
    """``pneumatic-twins run aeromovel --record BAG`` (paced: it would run for minutes), killed with
    SIGKILL once its MCAP holds ``chunks`` complete chunks; returns the MCAP path."""
    cmd = [sys.executable, "-c", "import sys; from twin_runtime.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "run", "aeromovel", "--record", str(bag),
           "--duration", "600", "--rate-factor", "20", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env or os.environ.copy())
    mcap = os.path.join(str(bag), os.path.basename(str(bag)) + "_0.mcap")
    try:
        ok = _wait_for(proc, lambda: os.path.exists(mcap)
                       and os.path.getsize(mcap) > chunks * CHUNK, 120)
        assert ok, proc.stderr.read().decode() if proc.poll() is not None else "no data"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    return mcap
