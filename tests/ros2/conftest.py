"""Fixtures of the ROS 2 interoperability tests: each test gets its own DDS domain, its own
configuration and a fresh `tandem ros` process. scripts/test-ros runs the whole session inside
a network namespace of its own (only `lo`), so no packet can leave the machine."""

import itertools
import os

import pytest

from peer import Peer, Tandem, write_config

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
_domains = itertools.count(11)


@pytest.fixture
def domain():
    return next(_domains)


@pytest.fixture
def start(tmp_path, domain):
    """start(camera=False, extra="", duration=0) -> (tandem, peer)."""
    made = []

    def _start(camera=False, extra="", duration=0.0, cameras=1, **peer_args):
        config = write_config(tmp_path, domain, camera, extra, cameras)
        peer = Peer(domain, **peer_args)
        tandem = Tandem(config, duration)
        made.append((tandem, peer))
        return tandem, peer

    yield _start
    for tandem, peer in made:
        tandem.kill()
        peer.close()
