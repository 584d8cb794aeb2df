"""Active air suspension (docs/control.md): the linearised car as a python-control ``StateSpace``
(:mod:`.linear`), held-input CVODES runs (:mod:`.held`), the skyhook, LQR and H-infinity
controllers (:mod:`.controllers`), their closed loop against the nonlinear car with the ride
metrics (:mod:`.closed_loop`) and the scenario comparison (:mod:`.scenarios`). MPC, the payload
step and ``airspring control`` are not built yet (issue 26)."""
