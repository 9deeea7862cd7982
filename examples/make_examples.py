"""Write the example worlds of this folder (deterministic: the same files every run).

    python examples/make_examples.py

- ``corridor.toml``: the paper's 8 x 3 x 4 m corridor, 12 three-ring beacons (``omniloc.default_world``).
- ``office.toml``: a 5 x 4 x 3 m office, four-ring beacons on a 1 m staggered lattice.
- ``hall.toml``: a 10 x 6 x 3.5 m hall, five-ring beacons on a 1.25 m lattice, codes reused out of view.
- ``warehouse.toml``: a 40 x 20 x 4 m warehouse, six-ring beacons on a 1.4 m lattice, 96 codes
  reused out of view in a seeded random order.

The office, hall and warehouse then get codes changed (``make_views_unique``) until every view
and any three beacons seen together identify the pose, so they localize without a prior.

``omniloc world --world examples/NAME.toml`` prints each one's coverage.
"""

from pathlib import Path

from omniloc.world.layout import tiled_world
from omniloc.world.model import Room, default_world, world_to_toml
from omniloc.world.uniqueness import make_views_unique

HERE = Path(__file__).resolve().parent

def _unique(world):
    """The world with codes changed until every view, and any three beacons seen together, identify the pose."""
    return make_views_unique(world, seed=1)[0]


EXAMPLES = {
    "office": lambda: _unique(tiled_world(Room(5.0, 4.0, 3.0), 1.0, 4, seed=1)),
    "corridor": default_world,
    "hall": lambda: _unique(tiled_world(Room(10.0, 6.0, 3.5), 1.25, 5, seed=1)),
    "warehouse": lambda: _unique(tiled_world(Room(40.0, 20.0, 4.0), 1.4, 6, seed=1)),
}


def main() -> None:
    for name, make in EXAMPLES.items():
        world = make()
        path = HERE / f"{name}.toml"
        path.write_text(world_to_toml(world))
        print(f"{path.name}: {len(world.beacons)} beacons, rings {world.ring_counts}, {len(set(world.codes))} codes")


if __name__ == "__main__":
    main()
