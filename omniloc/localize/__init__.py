"""Localization from detected beacons.

``trilateration`` (the paper's closed form, least-squares multilateration, DOP),
``alignment`` (2-D point-set alignment for the heading), ``tilt`` (camera
levelling from the ceiling plane), ``estimate`` (``estimate_pose``: association
with the map and the estimators), ``ekf`` (the constant-velocity filter that
fuses odometry and fixes). Import the submodule you need.
"""

#: The estimators of ``estimate_pose(method=...)``, best first. Defined here, where importing
#: costs nothing, so the command line can offer them without loading the compiled code.
METHODS = ("best", "pose", "lsq", "paper")
