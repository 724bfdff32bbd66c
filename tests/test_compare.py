"""``dropswell compare``: distances between experimental and model profiles on
synthetic data with known offsets, time interpolation, bad input."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from dropswell.imaging import compare
from dropswell.commands import compare as compare_command
from hierarchy.errors import InputError

THICKNESS = 1e-3


def cap_profile(height, radius=5e-3, n=300):
    """Top: spherical cap of apex height ``height`` over a disc of ``radius``,
    then the vertical side down to the base."""
    rho = (radius ** 2 + (height - THICKNESS) ** 2) / (2 * (height - THICKNESS))  # sphere radius
    centre = height - rho
    r_top = np.linspace(0.0, radius, n)
    z_top = centre + np.sqrt(rho ** 2 - r_top ** 2)
    z_side = np.linspace(z_top[-1], 0.0, 50)[1:]
    return np.concatenate([r_top, np.full_like(z_side, radius)]), np.concatenate([z_top, z_side]), (centre, rho)


def write_csv(path, profiles):
    with open(path, "w") as handle:
        handle.write("time_s,r_m,z_m\n")
        for t, (r, z) in sorted(profiles.items()):
            for a, b in zip(r, z):
                handle.write(f"{float(t)!r},{float(a)!r},{float(b)!r}\n")


@pytest.fixture
def run_dir(tmp_path):
    directory = tmp_path / "run"
    directory.mkdir()
    profiles = {60.0: cap_profile(1.2e-3)[:2], 120.0: cap_profile(1.6e-3)[:2]}
    write_csv(directory / "profiles.csv", profiles)
    (directory / "summary.json").write_text(json.dumps({"case": {"sample": {"thickness": THICKNESS}}}))
    return directory


def test_concentric_offset_is_measured_exactly(tmp_path, run_dir):
    """Experimental points on a sphere 20 um larger (concentric) than the model
    cap are 20 um from it: RMS = max = 20 um, relative to the 0.6 mm swelling."""
    offset = 20e-6
    _, _, (centre, rho) = cap_profile(1.6e-3)
    angle = np.linspace(0.0, np.arcsin(4.5e-3 / (rho + offset)), 80)
    r_exp, z_exp = (rho + offset) * np.sin(angle), centre + (rho + offset) * np.cos(angle)
    exp_csv = tmp_path / "exp.csv"
    write_csv(exp_csv, {120.0: (r_exp, z_exp)})
    result = compare.compare_profiles(exp_csv, run_dir, figures=False)
    entry = result["times"][0]
    assert entry["model_time_s"] == 120.0
    assert entry["rms_m"] == pytest.approx(offset, rel=2e-3)  # polyline chords: 300 segments
    assert entry["max_m"] == pytest.approx(offset, rel=2e-3)
    assert entry["swelling_height_m"] == pytest.approx(0.6e-3, rel=1e-9)
    assert entry["rms_relative"] == pytest.approx(offset / 0.6e-3, rel=2e-3)


def test_side_offset_and_max_versus_rms(tmp_path, run_dir):
    """Points on the side wall shifted outward by 50 um except one by 200 um."""
    z = np.linspace(0.1e-3, 0.9e-3, 9)
    r = np.full_like(z, 5e-3 + 50e-6)
    r[4] = 5e-3 + 200e-6
    exp_csv = tmp_path / "exp.csv"
    write_csv(exp_csv, {60.0: (r, z)})
    entry = compare.compare_profiles(exp_csv, run_dir, figures=False)["times"][0]
    assert entry["max_m"] == pytest.approx(200e-6, rel=1e-9)
    assert entry["rms_m"] == pytest.approx(np.sqrt((8 * 50e-6 ** 2 + 200e-6 ** 2) / 9), rel=1e-9)


def test_interpolation_in_time_between_output_times(tmp_path, run_dir):
    """Between the output times the model profile is interpolated linearly in
    time at equal arc-length fractions; at the mid time, the mean of the two
    profiles (computed here independently) matches to round-off."""
    r1, z1 = compare.resample_by_arc_length(*cap_profile(1.2e-3)[:2])
    r2, z2 = compare.resample_by_arc_length(*cap_profile(1.6e-3)[:2])
    w = 0.25
    r_mid, z_mid = (1 - w) * r1 + w * r2, (1 - w) * z1 + w * z2
    exp_csv = tmp_path / "exp.csv"
    write_csv(exp_csv, {75.0: (r_mid[::7], z_mid[::7] + 10e-6), 500.0: (r_mid, z_mid)})
    result = compare.compare_profiles(exp_csv, run_dir, figures=True, figure_dir=tmp_path / "figs")
    entry = result["times"][0]
    assert entry["interpolated_between_s"] == [60.0, 120.0] and entry["weight"] == pytest.approx(w)
    # a 10 um vertical shift: 10 um on the nearly flat top, less on the side wall
    assert entry["max_m"] == pytest.approx(10e-6, rel=1e-6)
    assert 3e-6 < entry["rms_m"] < 10e-6
    assert result["skipped_times_s"] == [500.0]
    assert open(entry["figure"], "rb").read(4) == b"\x89PNG"
    assert "interpolated" in compare_command.render(result)


def test_identical_profiles_have_zero_distance(tmp_path, run_dir):
    exp_csv = tmp_path / "exp.csv"
    write_csv(exp_csv, {60.0: cap_profile(1.2e-3)[:2]})
    entry = compare.compare_profiles(exp_csv, run_dir, figures=False)["times"][0]
    assert entry["max_m"] < 1e-15


def test_command_execute_and_reference_thickness(tmp_path, run_dir):
    (run_dir / "summary.json").unlink()
    exp_csv = tmp_path / "exp.csv"
    write_csv(exp_csv, {60.0: cap_profile(1.2e-3)[:2]})
    args = argparse.Namespace(profiles=str(exp_csv), run_dir=str(run_dir), figure_dir=None, reference_thickness=None, no_figures=True)
    result = compare_command.execute(args)
    assert result["reference_thickness_m"] is None and "rms_relative" not in result["times"][0]
    args.reference_thickness = "1 mm"
    result = compare_command.execute(args)
    assert result["times"][0]["swelling_height_m"] == pytest.approx(0.2e-3)


# ---------------------------------------------------------------- bad input
def test_bad_inputs(tmp_path, run_dir):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,r\n1,2\n")
    with pytest.raises(InputError, match="missing: r_m, z_m"):
        compare.compare_profiles(bad, run_dir)
    bad.write_text("time_s,r_m,z_m\n-1,0,1\n")
    with pytest.raises(InputError, match="non-negative times"):
        compare.compare_profiles(bad, run_dir)
    bad.write_text("time_s,r_m,z_m\n1,x,1\n")
    with pytest.raises(InputError, match="numbers"):
        compare.compare_profiles(bad, run_dir)
    bad.write_text("time_s,r_m,z_m\n1000,0,1\n")
    with pytest.raises(InputError, match="within the run's output times"):
        compare.compare_profiles(bad, run_dir)
    with pytest.raises(InputError, match="RUN_DIR"):
        compare.compare_profiles(bad, tmp_path / "nowhere")
    with pytest.raises(InputError, match="profiles.csv"):
        compare.compare_profiles(bad, tmp_path)


def test_cli_exit_status_2(tmp_path, run_dir):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,r_m,z_m\n1,0,1\n")
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "compare", str(bad), str(run_dir)], capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "time_s" in proc.stderr
    good = tmp_path / "good.csv"
    write_csv(good, {60.0: cap_profile(1.2e-3)[:2]})
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "compare", str(good), str(run_dir), "--json", "--no-figures"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["times"][0]["max_m"] < 1e-15


def test_end_to_end_run_images_profile_compare(tmp_path):
    """A real fv1d run of the seed disc; backlit images rendered from its
    profiles at 60 s and 180 s (40 um pixels, blur, noise) go through
    'dropswell profile' and back into 'dropswell compare': the experiment is
    the model itself, so the distances are the imaging error, < 2 pixels."""
    from dropswell.imaging import profiles as imaging
    from skimage import io

    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "run", "seed-disc", "--model", "fv1d", "--out", str(run_dir)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    model = compare.read_profiles_csv(run_dir / "profiles.csv")
    pixel = 40e-6
    images = []
    for t in (60.0, 180.0):
        r, z = model[t]
        image = imaging.render_backlit(r, z, pixel, (120, 800), axis_px=399.6, blur_px=1.2, noise=0.03, seed=int(t))
        path = tmp_path / f"disc_{t:g}s.png"
        io.imsave(path, (image * 255).astype("uint8"), check_contrast=False)
        images.append(str(path))
    exp_csv = tmp_path / "exp.csv"
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "profile", *images, "--pixel-size", "40 um", "--out", str(exp_csv)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "compare", str(exp_csv), str(run_dir), "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert [e["model_time_s"] for e in result["times"]] == [60.0, 180.0]
    for entry in result["times"]:
        assert entry["max_m"] < 2 * pixel
        assert entry["rms_m"] < 0.5 * pixel
        assert entry["swelling_height_m"] > 0
