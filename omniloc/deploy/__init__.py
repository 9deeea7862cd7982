"""From a design to a real ceiling: the believed map, printable beacons, the installation plan.

Modules: :mod:`~omniloc.deploy.map_error` (a believed beacon map that differs
from the true one, as a tape-measured or surveyed map does),
:mod:`~omniloc.deploy.page` (one page description written as SVG or PDF at
true scale), :mod:`~omniloc.deploy.printing` (the beacons' pages) and
:mod:`~omniloc.deploy.plan` (the installation plan). The survey itself is
:mod:`omniloc.localize.survey`.
"""
