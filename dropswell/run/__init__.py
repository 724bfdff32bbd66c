"""One case, one model: the Python API (``api``), the model registry and run
directory (``runner``), the files and figures of a run (``outputs``,
``figures``), and the process plumbing every command shares: progress lines,
interrupt handling, directory locks, safe file writes, the local process pool.

Imports nothing above it in dropswell (sweeps, calibration, maps, imaging,
report, commands); tests/test_architecture.py checks the layers."""
