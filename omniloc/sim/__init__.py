"""Running the loop: closed-loop ``simulation``, ``evaluate`` over a pose grid, parameter ``sweep``s, ``parallel`` runs.

Import the submodule you need; ``omniloc.simulate``, ``omniloc.run_sweep`` and
friends are re-exported from ``omniloc``.
"""
