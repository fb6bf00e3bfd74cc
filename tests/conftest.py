"""Shared fixtures. `simulated(kind, seed, storeys=2)` gives (cloud, truth) of a simulated building:
simulated once per test session, and kept on disk in pytest's cache between sessions under a key
of the simulator's own source, so a changed simulator never serves a stale scan. Treat the
returned objects as read-only."""
from __future__ import annotations

import functools
import hashlib
import pickle
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def simulated(request):
    """simulated(kind "simple" | "realistic" | "closed doors" | "survey", seed, storeys=2) -> (cloud, truth);
    "closed doors" is the realistic survey with half the doors closed; "survey" is
    `realistic_spec(seed, storeys)`: every clutter, site and scanner effect on (its site drawn from the seed);
    "indoor" is the simple building with its windows in frames, scanned from inside only (every
    exterior wall one-sided)."""
    from cloud2ifc.engine.sim import scanner as synthetic
    version = hashlib.sha1(Path(synthetic.__file__).read_bytes()).hexdigest()[:12]
    folder = request.config.cache.mkdir("cloud2ifc-sim")
    make = {"simple": synthetic.simple_building, "realistic": synthetic.realistic_building,
            "closed doors": functools.partial(synthetic.realistic_building, closed_door_fraction=0.5),
            "survey": lambda seed, storeys: synthetic.simulate(*synthetic.realistic_spec(seed, storeys)),
            "indoor": lambda seed, storeys: synthetic.simulate(
                synthetic.BuildingSpec(storeys=storeys, seed=seed, window_frames=True),
                synthetic.ScanSpec(seed=seed, outside_stations=False))}

    @functools.lru_cache(maxsize=None)
    def get(kind: str, seed: int, storeys: int = 2):
        path = folder / f"{version}-{kind}{seed}-{storeys}.pkl"
        if path.exists():
            return pickle.loads(path.read_bytes())
        data = make[kind](seed, storeys)
        path.write_bytes(pickle.dumps(data))
        return data
    return get
