"""Active air suspension (docs/control.md): the linearised car as a python-control ``StateSpace``
(:mod:`.linear`) and held-input CVODES runs (:mod:`.held`). Controllers, scenarios and
``airspring control`` are not built yet (issue 26, items 3-7)."""
