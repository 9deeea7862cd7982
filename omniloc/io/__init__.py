"""Files in and pictures out: image and camera files (``files``), plots (``plots``), detection overlays (``overlay``).

Import the submodule you need; plotting imports matplotlib only when called.
"""
