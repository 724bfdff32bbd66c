"""``dropswell profile``: silhouettes from backlit images (dropswell.imaging.profiles).

Synthetic backlit images are rendered from known profiles (area-sampled,
Gaussian blur 1.5 px, Gaussian noise 4 % of the full scale) and the extracted
profile must lie within 2 pixels of the true one everywhere (both ways: every
extracted point near the truth and every true point near the extraction).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys

import numpy as np
import pytest
from skimage import io

from dropswell.imaging import profiles as imaging
from dropswell.commands import profile as profile_command
from hierarchy.errors import InputError

PIXEL = 20e-6  # m


def mushroom_profile(R=5e-3, H=6e-3, bulge=0.8e-3, cap=1.2e-3):
    """Case-iii-like: a spherical-ish cap on a stem whose top bulges outwards."""
    top_radius = R + bulge
    r_top = np.linspace(0.0, top_radius, 200)
    z_top = H + cap * (1.0 - (r_top / top_radius) ** 2)
    z_side = np.linspace(H, 0.0, 200)[1:]
    r_side = R + bulge * (z_side / H) ** 3
    return np.concatenate([r_top, r_side]), np.concatenate([z_top, z_side])


def mesa_profile(R=6e-3, h0=1e-3, dh=0.5e-3, a=3e-3, w=0.6e-3):
    """Case-v-like: a thin disc with a raised plateau over the footprint."""
    r_top = np.linspace(0.0, R, 400)
    z_top = h0 + dh * 0.5 * (1.0 - np.tanh((r_top - a) / w))
    z_side = np.linspace(z_top[-1], 0.0, 100)[1:]
    return np.concatenate([r_top, np.full_like(z_side, R)]), np.concatenate([z_top, z_side])


def distance_to_polyline(r_line, z_line, r, z):
    """Distance of each point (r, z) to the polyline (r_line, z_line)."""
    P = np.column_stack([r, z])
    A = np.column_stack([r_line[:-1], z_line[:-1]])
    AB = np.column_stack([np.diff(r_line), np.diff(z_line)])
    L2 = np.maximum((AB ** 2).sum(1), 1e-300)
    t = np.clip(((P[:, None, :] - A[None]) * AB[None]).sum(2) / L2[None], 0.0, 1.0)
    Q = A[None] + t[..., None] * AB[None]
    return np.sqrt(((P[:, None, :] - Q) ** 2).sum(2)).min(1)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("name, make, shape", [("mushroom", mushroom_profile, (500, 800)), ("mesa", mesa_profile, (200, 800))])
def test_synthetic_images_give_profiles_within_two_pixels(name, make, shape, seed):
    r_true, z_true = make()
    axis = 401.3 + 3.1 * seed  # off-centre and off-grid
    image = imaging.render_backlit(r_true, z_true, PIXEL, shape, axis_px=axis, blur_px=1.5, noise=0.04, seed=seed)
    result = imaging.extract_profile(image, PIXEL)
    forward = distance_to_polyline(r_true, z_true, result.r_m, result.z_m) / PIXEL
    backward = distance_to_polyline(result.r_m, result.z_m, r_true, z_true) / PIXEL
    assert forward.max() < 2.0, (name, forward.max())
    assert backward.max() < 2.0, (name, backward.max())
    # away from the foot corner (rounded by the blur) the outline is sub-pixel
    assert np.sqrt(np.mean(forward ** 2)) < 0.3
    assert abs(result.axis_px - axis) < 0.2
    assert abs(result.baseline_px - (shape[0] - 25)) < 0.2
    # profile order: starts on the axis at the top, ends at the foot
    assert result.r_m[0] == 0.0 and result.z_m[0] == pytest.approx(z_true[0], abs=1.0 * PIXEL)
    assert result.z_m[-1] < 2.5 * PIXEL


def test_without_symmetrizing_the_right_half_alone_is_within_two_pixels():
    r_true, z_true = mesa_profile()
    image = imaging.render_backlit(r_true, z_true, PIXEL, (200, 800), axis_px=390.7, blur_px=1.5, noise=0.04, seed=5)
    result = imaging.extract_profile(image, PIXEL, symmetrize=False)
    assert distance_to_polyline(r_true, z_true, result.r_m, result.z_m).max() / PIXEL < 2.0


def _write_sequence(tmp_path, heights_mm=(1.0, 1.2)):
    paths = []
    for k, extra in enumerate(heights_mm):
        r, z = mesa_profile(dh=(extra - 1.0) * 1e-3 + 1e-4)
        image = imaging.render_backlit(r, z, PIXEL, (200, 800), blur_px=1.2, noise=0.03, seed=k)
        path = tmp_path / f"frame_{60 * (k + 1)}s.png"
        io.imsave(path, (image * 255).astype(np.uint8), check_contrast=False)
        paths.append(path)
    return paths


def _namespace(**kw):
    base = dict(pixel_size=None, reference_width=None, times=None, overlay_dir=None, no_symmetrize=False, smoothing=1.0)
    base.update(kw)
    return argparse.Namespace(**base)


def test_command_writes_profiles_csv_with_times_from_names_and_overlays(tmp_path):
    paths = _write_sequence(tmp_path)
    out = tmp_path / "exp" / "profiles.csv"
    result = profile_command.execute(_namespace(images=[str(p) for p in paths[::-1]], pixel_size="20 um", out=str(out)))
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["time_s", "r_m", "z_m"]
    times = sorted({float(row["time_s"]) for row in rows})
    assert times == [60.0, 120.0]
    assert [f["time_s"] for f in result["frames"]] == [60.0, 120.0]  # sorted in time
    for figure in result["overlays"]:
        assert (tmp_path / "exp" / "profiles_overlays").is_dir()
        assert open(figure, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert "height" in profile_command.render(result)


def test_reference_width_sets_the_pixel_size(tmp_path):
    """The mesa's foot is 12 mm wide; the pixel size follows from it to < 0.5 %."""
    paths = _write_sequence(tmp_path, heights_mm=(1.0,))
    out = tmp_path / "p.csv"
    result = profile_command.execute(_namespace(images=[str(paths[0])], reference_width="12 mm", out=str(out)))
    assert result["pixel_size_m"] == pytest.approx(PIXEL, rel=5e-3)


def test_times_from_csv(tmp_path):
    paths = _write_sequence(tmp_path)
    renamed = []
    for k, p in enumerate(paths):
        q = p.with_name(f"img{k}.png")
        p.rename(q)
        renamed.append(q)
    times = tmp_path / "times.csv"
    times.write_text("image,time_s\nimg0.png,30\nimg1.png,90.5\n")
    result = profile_command.execute(_namespace(images=[str(p) for p in renamed], pixel_size="0.02 mm", times=str(times), out=str(tmp_path / "o.csv")))
    assert [f["time_s"] for f in result["frames"]] == [30.0, 90.5]


@pytest.mark.parametrize("name, expected", [
    ("frame_120s.png", 120.0), ("t=2.5min.tif", 150.0), ("img-0750ms.jpg", 0.75), ("run3_t12s.png", 12.0),
])
def test_time_from_file_name(name, expected):
    assert imaging.time_from_name(name) == pytest.approx(expected)


# ---------------------------------------------------------------- bad input
def test_file_name_without_time_unit_is_refused():
    with pytest.raises(InputError, match="time and unit"):
        imaging.time_from_name("img_0012.png")


@pytest.mark.parametrize("text", ["12", "0.5", "", "twelve um", "12 s"])
def test_pixel_size_needs_a_length_unit(text):
    with pytest.raises(InputError, match="--pixel-size"):
        imaging.parse_pixel_size(text)


def test_pixel_size_with_units_parses():
    assert imaging.parse_pixel_size("12 um") == pytest.approx(12e-6)
    assert imaging.parse_pixel_size("0.012 mm") == pytest.approx(12e-6)
    assert imaging.parse_pixel_size("12 µm") == pytest.approx(12e-6)


def test_a_file_that_is_not_an_image_is_refused(tmp_path):
    fake = tmp_path / "frame_1s.png"
    fake.write_text("this is not a PNG")
    with pytest.raises(InputError, match="readable PNG, TIFF or JPEG"):
        imaging.load_grayscale(fake)
    with pytest.raises(InputError, match="existing image"):
        imaging.load_grayscale(tmp_path / "missing_1s.png")
    text = tmp_path / "frame_1s.txt"
    text.write_text("x")
    with pytest.raises(InputError, match="ending in"):
        imaging.load_grayscale(text)


def test_uniform_or_bandless_images_have_no_silhouette():
    with pytest.raises(InputError, match="no silhouette found"):
        imaging.extract_profile(np.full((100, 100), 0.9), PIXEL)
    noisy = np.clip(0.9 + 0.05 * np.random.default_rng(0).standard_normal((100, 100)), 0, 1)
    with pytest.raises(InputError, match="substrate band|no silhouette"):
        imaging.extract_profile(noisy, PIXEL)
    band_only = np.full((100, 100), 0.9)
    band_only[80:, :] = 0.1
    with pytest.raises(InputError, match="no silhouette found"):
        imaging.extract_profile(band_only, PIXEL)


def test_silhouette_touching_the_border_is_refused():
    # (a sample wider than the frame is indistinguishable from a thick
    # substrate band; documented as a limit in dropswell.imaging.profiles)
    r, z = mesa_profile(R=6e-3)  # cut by the right border
    image = imaging.render_backlit(r, z, PIXEL, (200, 800), axis_px=600, blur_px=1.0, noise=0.02)
    with pytest.raises(InputError, match="inside the frame"):
        imaging.extract_profile(image, PIXEL)


def test_cli_exit_status_2_with_one_line_reason(tmp_path):
    fake = tmp_path / "frame_1s.png"
    fake.write_text("not an image")
    proc = subprocess.run(
        [sys.executable, "-m", "dropswell.cli", "profile", str(fake), "--pixel-size", "12 um", "--out", str(tmp_path / "o.csv")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "IMAGE" in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "dropswell.cli", "profile", str(fake), "--pixel-size", "12", "--out", str(tmp_path / "o.csv")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2 and "--pixel-size" in proc.stderr and "unit" in proc.stderr
    blank = tmp_path / "blank_2s.png"
    io.imsave(blank, np.full((60, 80), 230, dtype=np.uint8), check_contrast=False)
    proc = subprocess.run(
        [sys.executable, "-m", "dropswell.cli", "profile", str(blank), "--pixel-size", "12 um", "--out", str(tmp_path / "o.csv")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "no silhouette found" in proc.stderr


@pytest.mark.parametrize("suffix, rgb", [(".tif", False), (".tiff", True), (".jpg", True), (".png", True)])
def test_tiff_jpeg_and_rgb_files_read_and_extract(tmp_path, suffix, rgb):
    """16-bit gray TIFF, RGB TIFF, RGB JPEG (quality 90: block artefacts), RGB PNG."""
    r_true, z_true = mesa_profile()
    image = imaging.render_backlit(r_true, z_true, PIXEL, (200, 800), axis_px=402.2, blur_px=1.5, noise=0.03, seed=4)
    path = tmp_path / f"frame_30s{suffix}"
    if suffix == ".tif":
        io.imsave(path, (image * 65535).astype(np.uint16), check_contrast=False)
    else:
        pixels = (image * 255).astype(np.uint8)
        pixels = np.stack([pixels] * 3, axis=-1) if rgb else pixels
        kwargs = {"quality": 90} if suffix == ".jpg" else {}
        io.imsave(path, pixels, check_contrast=False, **kwargs)
    gray = imaging.load_grayscale(path)
    assert gray.shape == (200, 800) and 0.0 <= gray.min() and gray.max() <= 1.0
    result = imaging.extract_profile(gray, PIXEL)
    assert distance_to_polyline(r_true, z_true, result.r_m, result.z_m).max() / PIXEL < 2.0
