"""Shared fixtures: ``netns``, a private network namespace for cross-process bus tests."""
from __future__ import annotations

import netns as _netns

#: Session-scoped: the name of a fresh network namespace holding only ``lo`` (multicast
#: routed to it); tests using it are skipped, with the reason, where none can be made.
netns = _netns.netns_fixture(scope="session")
