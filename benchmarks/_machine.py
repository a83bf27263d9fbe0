"""What every benchmark writes down about the machine it ran on (docs/performance.md asks for it)."""
import os
import platform


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else what platform knows."""
    cpu = platform.processor() or platform.machine() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            return next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        return cpu


def machine(**extra) -> dict:
    """CPU model, core count, Python and the 1-min load average before the run, plus ``extra``."""
    return {"cpu": cpu_model(), "nproc": os.cpu_count(), "python": platform.python_version(),
            "load_average_1min_before": os.getloadavg()[0], **extra}
