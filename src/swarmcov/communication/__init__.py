"""A swarm that talks over a radio: the communication models (``[communication]``), the
network that carries measurements and beacons between the robots, and each robot's own
estimator. See ``docs/communication.md``."""

from .models import Disk, DiskParams, Perfect, PerfectParams, disk_links
from .network import BEACON_BYTES, HEADER_BYTES, MEASUREMENT_BYTES, Network

__all__ = [
    "BEACON_BYTES",
    "Disk",
    "DiskParams",
    "HEADER_BYTES",
    "MEASUREMENT_BYTES",
    "Network",
    "Perfect",
    "PerfectParams",
    "disk_links",
]
