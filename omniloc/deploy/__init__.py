"""From a design to a real ceiling: the believed map, printable beacons, the installation plan.

Modules: :mod:`~omniloc.deploy.map_error` (a believed beacon map that differs
from the true one, as a tape-measured or surveyed map does), and the printing
and planning modules. The survey itself is :mod:`omniloc.localize.survey`.
"""
