"""Fitting material parameters to observations (``dropswell calibrate``,
``dropswell fit-diffusivity``).

``engine`` (weighted least squares, intervals, status), ``observations`` (the
observation kinds and the file that lists them), ``forward`` (the model runs
behind each observation, through the sweep store), ``hypotheses`` (rival
mechanism models compared on the same data), ``admissibility`` (the
literature's bounds), ``explain`` (the "what explains it" verdict and its
report section), ``figures``, and ``uptake_fit`` (diffusivity from a mass
uptake curve). Method: docs/parts/calibrate.md, docs/parts/calibration.md."""
