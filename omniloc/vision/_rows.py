"""The rows of decoded beacons that the grouping, enclosure and pass kernels hand on (private)."""

from __future__ import annotations

from collections import namedtuple

from .._jit import njit

#: Decoded beacons, one row each: members (n, R) stats rows, outer first; n_members (n,); u, v (n,)
#: centroid [pixels]; radii (n, R) disk radii, largest first [pixels]; n_pixels (n,); classes (n, R)
#: code digits. A kernel returns the count beside them: (n, BeaconRows), rows past n unused.
BeaconRows = namedtuple("BeaconRows", ["members", "n_members", "u", "v", "radii", "n_pixels", "classes"])


@njit(inner=True)
def _copy_beacon(src, i, dst, k):
    """Row ``i`` of the BeaconRows ``src`` into row ``k`` of ``dst`` (same ring count), element by
    element: plain loops, so there is no slice-assignment shape check to compile."""
    dst.n_members[k] = src.n_members[i]
    dst.u[k] = src.u[i]
    dst.v[k] = src.v[i]
    dst.n_pixels[k] = src.n_pixels[i]
    for m in range(dst.members.shape[1]):
        dst.members[k, m] = src.members[i, m]
        dst.radii[k, m] = src.radii[i, m]
        dst.classes[k, m] = src.classes[i, m]
