"""Test-wide settings: DDS stays on loopback and every test process gets its own ROS domain."""
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _claim_domain() -> str:
    """A ROS domain no other pytest process on this machine holds (1..100 are safe for Fast DDS port
    arithmetic). The claim is an flock held for the life of this process, so concurrent test runs never
    share a domain and a crashed run frees its claim; children inherit the domain through the env."""
    import fcntl
    import tempfile

    base = os.path.join(tempfile.gettempdir(), f"skill_critic_ros-domains-{os.getuid()}")
    os.makedirs(base, exist_ok=True)
    start = os.getpid() % 100
    for i in range(100):
        d = 1 + (start + i) % 100
        fd = os.open(os.path.join(base, f"{d}.lock"), os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        globals()["_DOMAIN_LOCK_FD"] = fd  # kept open: the claim lasts as long as this process
        return str(d)
    raise RuntimeError(f"all ROS domains 1..100 are claimed by other test runs (locks in {base})")


# One domain per pytest process; children inherit it.
if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = _claim_domain()
os.environ.setdefault("OMP_NUM_THREADS", "1")

try:  # keep CPU tests predictable on a 2-core machine
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
