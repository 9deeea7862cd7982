"""Localization from detected beacons.

``trilateration`` (the paper's closed form, least-squares multilateration, DOP),
``alignment`` (2-D point-set alignment for the heading), ``tilt`` (camera
levelling from the ceiling plane), ``association`` (detections to map beacons),
``estimate`` (``estimate_pose``: association with the map and the estimators),
``kalman`` (the gated pose update both filters share), ``ekf`` (the filter that
fuses odometry and fixes in the closed loop), ``track`` (a constant-velocity filter
over a recorded sequence), ``survey`` (the beacon map from recorded frames).
Import the submodule you need.
"""

#: The estimators of ``estimate_pose(method=...)``, best first. Defined here, where importing
#: costs nothing, so the command line can offer them without loading the compiled code.
METHODS = ("best", "pose", "lsq", "paper")
#: The closed loop's estimators (``ekf.make_estimator``), likewise defined where importing is free.
ESTIMATORS = ("ekf", "raw")
