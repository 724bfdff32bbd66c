"""Experimental side views: ``profiles`` extracts sample profiles from
backlit images (``dropswell profile``), ``compare`` measures them against a
run's profiles (``dropswell compare``). Method: docs/parts/calibration.md."""
