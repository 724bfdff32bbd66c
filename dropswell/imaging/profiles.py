"""Sample profiles from backlit side-view images (``dropswell profile``).

What an image must show (docs/parts/calibration.md, section 1): a dark sample silhouette on a
bright backlight, resting on a substrate that shows as a dark band across the
whole width. The steps, each in its own function:

1. :func:`load_grayscale` reads PNG / TIFF / JPEG (any bit depth, gray, RGB or
   RGBA) into floats in [0, 1].
2. The image is smoothed with a Gaussian of ``smoothing_px`` (1 px) so that
   sensor noise does not fragment the outline, and Otsu's threshold of the
   smoothed image separates dark from bright. For a blurred step edge Otsu's
   threshold sits near the midpoint of the two class means, which is where a
   symmetric blur puts the true edge.
3. The substrate band: the lowest run of rows that are dark across at least
   ``band_fraction`` (95 %) of the width. Its top edge is the baseline.
4. The silhouette: the dark connected region above the band that touches it.
5. The outline: the iso-contour of the smoothed image at Otsu's level
   (marching squares, sub-pixel), restricted to the part above the baseline.
   The baseline height is refined to sub-pixel accuracy as the median height
   of that same contour along the band's top edge beside the sample.
6. The axis: the x-centroid of the silhouette polygon (outline closed along
   the baseline). For an axisymmetric sample seen from the side this is the
   symmetry axis.
7. The profile: the outline split at the axis into a right and a left branch
   (the left mirrored), both parametrised by their arc-length fraction from
   the axis to the foot; with ``symmetrize`` (default) the two are averaged
   point by point, halving the noise. ``r`` is measured from the axis,
   ``z`` up from the baseline; order: top surface from the axis to the edge,
   then down the side (the order of ``profiles.csv``).

Pixel size: either given (``--pixel-size "12 um"``, a length *with* a unit),
or from a reference length in the image: ``reference_width`` is the known
width of the silhouette at the baseline in the first image of the sequence
(for a sample that has not swollen yet, its as-made diameter ``2 R_s``). The
silhouette's width is measured on the outline at ``reference_height_px``
(3 px) above the baseline, where the foot's blur no longer matters.

Times: from a CSV with columns ``image,time_s`` (``image`` = file name), or
from the file names: the last number followed by a time unit in the file's
stem (``frame_120s.png``, ``t=2.5min.tif``, ``img-0750ms.jpg``). A file name
without a unit is ambiguous (frame index or seconds?) and is rejected.

Assumptions (documented limits): the substrate is level in the image (the
camera is not rolled) and the sample lies wholly inside the frame. A sample
cut by one border is refused; a sample wider than the whole frame cannot be
told from a thick substrate band and is not detected.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError
from hierarchy.units import parse_quantity

from ..run.safe_io import atomic_path, write_text

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".jpg", ".jpeg")
TIME_UNITS = {"ms": 1e-3, "s": 1.0, "sec": 1.0, "min": 60.0, "h": 3600.0}
_TIME_IN_NAME = re.compile(r"(\d+(?:\.\d+)?)\s*(ms|sec|min|s|h)(?![a-z])", re.IGNORECASE)
_LENGTH_WITH_UNIT = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*[A-Za-zµμ]")


@dataclass
class ProfileExtraction:
    """One image's outline, in pixels and in metres."""

    r_m: np.ndarray
    z_m: np.ndarray
    baseline_px: float  # row (image y, down) of the baseline
    axis_px: float  # column (image x) of the symmetry axis
    threshold: float  # Otsu level of the smoothed image, in [0, 1]
    pixel_size_m: float
    outline_px: np.ndarray = field(repr=False)  # (n, 2) columns x, y of the outline above the baseline
    shape_px: tuple = ()

    @property
    def height_m(self) -> float:
        return float(np.max(self.z_m))

    @property
    def width_m(self) -> float:
        return float(2.0 * np.max(self.r_m))


# --------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------
def parse_pixel_size(text, field_name: str = "--pixel-size") -> float:
    """A length with an explicit unit (``"12 um"``) -> metres per pixel.

    A bare number is refused: "12" could be micrometres or metres, and a
    wrong guess silently scales every result.
    """
    if not isinstance(text, str) or not _LENGTH_WITH_UNIT.match(text):
        raise InputError(field_name, text, "a length with a unit, such as '12 um' or '0.012 mm'")
    value = parse_quantity(text.replace("µ", "u").replace("μ", "u"), "length", field_name)
    if not value > 0:
        raise InputError(field_name, text, "a positive length")
    return value


def load_grayscale(path) -> np.ndarray:
    """Image file -> 2-D float array in [0, 1] (InputError if it is not an image)."""
    from skimage import io
    from skimage.color import rgb2gray, rgba2rgb

    path = Path(path)
    if not path.is_file():
        raise InputError("IMAGE", str(path), "an existing image file")
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError("IMAGE", str(path), "an image file ending in " + ", ".join(IMAGE_SUFFIXES))
    try:
        image = io.imread(str(path))
    except Exception as error:  # noqa: BLE001 (imageio / tifffile / PIL raise many kinds)
        raise InputError("IMAGE", str(path), f"a readable PNG, TIFF or JPEG image ({type(error).__name__})") from None
    image = np.asarray(image)
    if image.dtype == object or image.ndim not in (2, 3) or min(image.shape[:2]) < 8:
        raise InputError("IMAGE", str(path), "a 2-D image of at least 8 x 8 pixels")
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = rgba2rgb(image)
        elif image.shape[2] == 3:
            image = rgb2gray(image)
        elif image.shape[2] == 1:
            image = image[..., 0]
        else:
            raise InputError("IMAGE", str(path), "a gray, RGB or RGBA image")
        if image.ndim == 3:
            image = rgb2gray(image)
    if np.issubdtype(image.dtype, np.integer):
        image = image.astype(np.float64) / float(np.iinfo(image.dtype).max)
    image = np.asarray(image, dtype=np.float64)
    if not np.all(np.isfinite(image)):
        raise InputError("IMAGE", str(path), "an image with finite pixel values")
    return image


def time_from_name(path) -> float:
    """Time in seconds from a file name such as ``frame_120s.png``."""
    stem = Path(path).stem
    matches = list(_TIME_IN_NAME.finditer(stem))
    if not matches:
        raise InputError(
            "IMAGE", Path(path).name,
            "a file name with a time and unit (e.g. 'frame_120s.png', 't=2.5min.tif') or --times CSV",
        )
    value, unit = matches[-1].groups()
    return float(value) * TIME_UNITS[unit.lower()]


def times_from_csv(csv_path, images) -> list[float]:
    """Times of ``images`` from a CSV with columns ``image,time_s``."""
    csv_path = Path(csv_path)
    try:
        with csv_path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError("--times", str(csv_path), f"a readable CSV file ({type(error).__name__})") from None
    if not rows or not {"image", "time_s"} <= set(rows[0]):
        raise InputError("--times", str(csv_path), "a CSV with columns image,time_s")
    table = {}
    for row in rows:
        try:
            table[Path(row["image"]).name] = float(row["time_s"])
        except (TypeError, ValueError):
            raise InputError("--times", row.get("time_s"), "a number of seconds in column time_s") from None
    times = []
    for image in images:
        name = Path(image).name
        if name not in table:
            raise InputError("--times", str(csv_path), f"a row for image {name}")
        times.append(table[name])
    return times


# --------------------------------------------------------------------------
# image analysis
# --------------------------------------------------------------------------
def extract_profile(
    gray: np.ndarray,
    pixel_size_m: float,
    *,
    smoothing_px: float = 1.0,
    band_fraction: float = 0.95,
    symmetrize: bool = True,
    source: str = "image",
) -> ProfileExtraction:
    """Outline of the sample above the substrate band, see the module docstring."""
    from skimage import filters, measure

    gray = np.asarray(gray, dtype=np.float64)
    if gray.ndim != 2:
        raise InputError("IMAGE", source, "a 2-D (gray) image")
    if float(np.ptp(gray)) < 1e-6:
        raise InputError("IMAGE", source, "an image with contrast (it is uniform: no silhouette found)")
    smooth = filters.gaussian(gray, sigma=smoothing_px, preserve_range=True) if smoothing_px > 0 else gray
    level = float(filters.threshold_otsu(smooth))
    dark = smooth < level
    height, width = gray.shape

    band_top = _substrate_band_top(dark, band_fraction, source)
    silhouette = _silhouette_mask(dark, band_top, source)

    # outline: iso-contour at Otsu's level of the rows down to one row inside the band
    crop = smooth[: band_top + 2, :]
    contours = measure.find_contours(crop, level)
    if not contours:
        raise InputError("IMAGE", source, "an image with a dark silhouette on a bright background (no silhouette found)")
    cols = np.nonzero(silhouette.any(axis=0))[0]
    x_lo, x_hi = cols[0], cols[-1]
    outline = _outline_touching_silhouette(contours, x_lo, x_hi)
    y, x = outline[:, 0], outline[:, 1]

    margin = 3.0 * smoothing_px + 3.0
    beside = (x < x_lo - margin) | (x > x_hi + margin)
    beside &= y > band_top - 3.0
    baseline = float(np.median(y[beside])) if np.count_nonzero(beside) >= 3 else band_top - 0.5

    above = y < baseline - 0.5
    run = _longest_true_run(above & (x > x_lo - margin) & (x < x_hi + margin))
    if run is None or run[1] - run[0] < 6:
        raise InputError("IMAGE", source, "a silhouette taller than a pixel above the substrate (no silhouette found)")
    y, x = y[run[0] : run[1]], x[run[0] : run[1]]
    if x[0] > x[-1]:  # orient left foot -> top -> right foot
        x, y = x[::-1], y[::-1]

    axis = _polygon_centroid_x(x, baseline - y)
    right, left = _split_at_axis(x, y, axis, source)
    r_right, z_right = right[0] - axis, baseline - right[1]
    r_left, z_left = axis - left[0], baseline - left[1]
    if symmetrize:
        n = max(len(r_right), len(r_left))
        r_px = 0.5 * (_resample(r_right, z_right, n)[0] + _resample(r_left, z_left, n)[0])
        z_px = 0.5 * (_resample(r_right, z_right, n)[1] + _resample(r_left, z_left, n)[1])
    else:
        r_px, z_px = r_right, z_right
    r_px = np.maximum(r_px, 0.0)
    z_px = np.maximum(z_px, 0.0)
    return ProfileExtraction(
        r_m=r_px * pixel_size_m, z_m=z_px * pixel_size_m, baseline_px=baseline, axis_px=axis,
        threshold=level, pixel_size_m=pixel_size_m, outline_px=np.column_stack([x, y]),
        shape_px=(height, width),
    )


def silhouette_width_px(extraction: ProfileExtraction, height_px: float = 3.0) -> float:
    """Width of the silhouette (outline) at ``height_px`` above the baseline."""
    x, y = extraction.outline_px[:, 0], extraction.outline_px[:, 1]
    h = extraction.baseline_px - y
    crossings = []
    for k in range(len(h) - 1):
        if (h[k] - height_px) * (h[k + 1] - height_px) <= 0 and h[k] != h[k + 1]:
            s = (height_px - h[k]) / (h[k + 1] - h[k])
            crossings.append(x[k] + s * (x[k + 1] - x[k]))
    if len(crossings) < 2:
        raise InputError("--reference-width", height_px, "a silhouette at least a few pixels tall at its foot")
    return float(max(crossings) - min(crossings))


def _substrate_band_top(dark, band_fraction, source) -> int:
    full = dark.mean(axis=1) >= band_fraction
    rows = np.nonzero(full)[0]
    if rows.size == 0:
        raise InputError("IMAGE", source, "a dark substrate band across the whole width at the bottom (none found)")
    bottom = rows[-1]
    top = bottom
    while top - 1 >= 0 and full[top - 1]:
        top -= 1
    if top < 3:
        raise InputError("IMAGE", source, "a bright background above the substrate band (the image is dark: no silhouette found)")
    # beside the sample, just above the band, the backlight must show at both
    # image borders; otherwise the "band" found may be a sample wider than the frame
    edge_rows = dark[max(top - 4, 0) : top - 1, :]
    if edge_rows[:, :3].mean() > 0.5 or edge_rows[:, -3:].mean() > 0.5:
        raise InputError("IMAGE", source, "a silhouette wholly inside the frame, backlight visible beside it at both borders")
    return int(top)


def _silhouette_mask(dark, band_top, source) -> np.ndarray:
    from skimage import measure

    region = dark[: band_top + 1, :]
    labels = measure.label(region, connectivity=2)
    band_labels = set(np.unique(labels[band_top, :])) - {0}
    mask = np.isin(labels, list(band_labels)) if band_labels else np.zeros_like(region)
    # the rows just above the band are partly dark from blur and noise: judge
    # the silhouette (and its extent) on the rows clearly above the band
    mask = mask[: max(band_top - 3, 0), :]
    if np.count_nonzero(mask) < 9:
        raise InputError("IMAGE", source, "a dark silhouette standing on the substrate band (no silhouette found)")
    cols = np.nonzero(mask.any(axis=0))[0]
    if cols[0] == 0 or cols[-1] == dark.shape[1] - 1:
        raise InputError("IMAGE", source, "a silhouette wholly inside the frame (it touches the left or right border)")
    if mask[0, :].any():
        raise InputError("IMAGE", source, "a silhouette wholly inside the frame (it touches the top border)")
    return mask


def _outline_touching_silhouette(contours, x_lo, x_hi) -> np.ndarray:
    """The longest contour that spans the silhouette's columns."""
    best, best_len = None, -1.0
    for contour in contours:
        x = contour[:, 1]
        if x.min() > x_lo + 1 or x.max() < x_hi - 1:
            continue
        length = float(np.sum(np.hypot(*np.diff(contour, axis=0).T)))
        if length > best_len:
            best, best_len = contour, length
    if best is None:
        best = max(contours, key=len)
    return best


def _longest_true_run(flags):
    best, start = None, None
    for k, flag in enumerate(np.append(flags, False)):
        if flag and start is None:
            start = k
        elif not flag and start is not None:
            if best is None or k - start > best[1] - best[0]:
                best = (start, k)
            start = None
    return best


def _polygon_centroid_x(x, h) -> float:
    """x-centroid of the polygon outline (x, h) closed along h = 0."""
    xs = np.concatenate([[x[0]], x, [x[-1]]])
    hs = np.concatenate([[0.0], h, [0.0]])
    cross = xs[:-1] * hs[1:] - xs[1:] * hs[:-1]
    area = 0.5 * np.sum(cross)
    if abs(area) < 1.0:
        return float(0.5 * (x[0] + x[-1]))
    return float(np.sum((xs[:-1] + xs[1:]) * cross) / (6.0 * area))


def _split_at_axis(x, y, axis, source):
    """Right and left branches from the outline's (highest) crossing of the axis."""
    side = x - axis
    crossings = np.nonzero(np.signbit(side[:-1]) != np.signbit(side[1:]))[0]
    if crossings.size == 0:
        raise InputError("IMAGE", source, "a silhouette whose outline crosses its own axis (no silhouette found)")
    k = crossings[np.argmin(y[crossings])]
    s = side[k] / (side[k] - side[k + 1]) if side[k] != side[k + 1] else 0.0
    y_axis = y[k] + s * (y[k + 1] - y[k])
    right = (np.concatenate([[axis], x[k + 1 :]]), np.concatenate([[y_axis], y[k + 1 :]]))
    left = (np.concatenate([[axis], x[k::-1]]), np.concatenate([[y_axis], y[k::-1]]))
    return right, left


def _resample(r, z, n):
    """``n`` points at equal arc-length fractions along the polyline (r, z)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))])
    if s[-1] <= 0:
        return np.full(n, r[0]), np.full(n, z[0])
    u = np.linspace(0.0, 1.0, n) * s[-1]
    return np.interp(u, s, r), np.interp(u, s, z)


# --------------------------------------------------------------------------
# synthetic images (tests, documentation, checking a setup)
# --------------------------------------------------------------------------
def render_backlit(
    r_m, z_m, pixel_size_m: float, shape: tuple[int, int], *, axis_px: float | None = None,
    baseline_px: float | None = None, band_height_px: int = 25, dark: float = 0.08, bright: float = 0.92,
    blur_px: float = 1.5, noise: float = 0.03, supersample: int = 4, seed: int = 0,
) -> np.ndarray:
    """Render a backlit side view of an axisymmetric profile (r from the axis,
    z up from the baseline, axis to edge then down the side): dark silhouette
    and substrate band on a bright background, area-sampled (anti-aliased),
    Gaussian-blurred by ``blur_px`` and with Gaussian noise of std ``noise``."""
    from skimage import filters

    height, width = shape
    axis_px = width / 2.0 if axis_px is None else axis_px
    baseline_px = height - band_height_px if baseline_px is None else baseline_px
    r_px = np.asarray(r_m, float) / pixel_size_m
    z_px = np.asarray(z_m, float) / pixel_size_m
    # closed outline in image coordinates (x right, y down), mirrored about the axis
    x_poly = np.concatenate([axis_px - r_px[::-1], axis_px + r_px])
    y_poly = np.concatenate([baseline_px - z_px[::-1], baseline_px - z_px])
    x_poly = np.concatenate([x_poly, [x_poly[-1], x_poly[0]]])
    y_poly = np.concatenate([y_poly, [baseline_px + 1.0, baseline_px + 1.0]])
    # area sampling: a k x k sub-grid per pixel; pixel (i, j) is centred on
    # (x = j, y = i) as in scikit-image, so it covers [j - 1/2, j + 1/2)
    k = supersample
    inside = _scanline_fill(x_poly, y_poly, height * k, width * k, k)
    sub_y = (np.arange(height * k) + 0.5) / k - 0.5
    inside |= (sub_y >= baseline_px)[:, None]
    coverage = inside.reshape(height, k, width, k).mean(axis=(1, 3))
    image = bright - (bright - dark) * coverage
    if blur_px > 0:
        image = filters.gaussian(image, sigma=blur_px, preserve_range=True)
    rng = np.random.default_rng(seed)
    image = image + noise * rng.standard_normal(image.shape)
    return np.clip(image, 0.0, 1.0)


def _scanline_fill(x_poly, y_poly, n_rows, n_cols, k) -> np.ndarray:
    """Even-odd fill of a closed polygon (image coordinates) on a grid ``k``
    times finer than the image: sub-cell (q, m) is centred on
    ``((m + 1/2)/k - 1/2, (q + 1/2)/k - 1/2)``."""
    x1, y1 = np.asarray(x_poly, float), np.asarray(y_poly, float)
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    yc = (np.arange(n_rows) + 0.5) / k - 0.5
    xc = (np.arange(n_cols) + 0.5) / k - 0.5
    inside = np.zeros((n_rows, n_cols), dtype=bool)
    lo, hi = np.minimum(y1, y2), np.maximum(y1, y2)
    for q, y in enumerate(yc):
        hit = (lo <= y) & (y < hi)
        if not np.any(hit):
            continue
        t = (y - y1[hit]) / (y2[hit] - y1[hit])
        xs = np.sort(x1[hit] + t * (x2[hit] - x1[hit]))
        counts = np.searchsorted(xs, xc)  # crossings left of each sub-cell centre
        inside[q] = counts % 2 == 1
    return inside


# --------------------------------------------------------------------------
# figure
# --------------------------------------------------------------------------
def overlay_figure(gray: np.ndarray, extraction: ProfileExtraction, path, title: str = "") -> None:
    """PNG of the image with the extracted outline, baseline and axis."""
    from ..plot import subplots

    h, w = gray.shape
    fig, ax = subplots(figsize=(8, 8 * h / max(w, 1) + 0.6))
    ax.imshow(gray, cmap="gray", vmin=0, vmax=1)
    px = extraction.pixel_size_m
    r_px, z_px = extraction.r_m / px, extraction.z_m / px
    ax.plot(extraction.axis_px + r_px, extraction.baseline_px - z_px, "-", color="tab:orange", lw=1.2, label="profile (right)")
    ax.plot(extraction.axis_px - r_px, extraction.baseline_px - z_px, "-", color="tab:orange", lw=1.2, alpha=0.6)
    ax.axhline(extraction.baseline_px, color="tab:cyan", lw=0.8, ls="--", label="baseline")
    ax.axvline(extraction.axis_px, color="tab:green", lw=0.8, ls=":", label="axis")
    ax.set_title(title or f"height {extraction.height_m * 1e3:.3f} mm, width {extraction.width_m * 1e3:.3f} mm")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_axis_off()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


# --------------------------------------------------------------------------
# the whole command
# --------------------------------------------------------------------------
def profiles_from_images(
    images, out_csv, *, pixel_size=None, reference_width=None, times_csv=None,
    overlay_dir=None, symmetrize=True, smoothing_px: float = 1.0, defer_overlays=None,
) -> dict:
    """Extract every image's profile and write ``out_csv`` (time_s,r_m,z_m), then
    the overlay PNGs, or hand their writer to ``defer_overlays(callable)``
    (the CLI writes them after printing the result). Nothing is written unless
    every image gave a profile; each file is written atomically."""
    images = [Path(p) for p in images]
    if not images:
        raise InputError("IMAGE", "(none)", "at least one image")
    if (pixel_size is None) == (reference_width is None):
        raise InputError("--pixel-size", pixel_size, "exactly one of --pixel-size or --reference-width")
    # cheap checks of the arguments first, then the images
    if pixel_size is not None:
        parse_pixel_size(pixel_size)
    else:
        parse_pixel_size(reference_width, "--reference-width")
    times = times_from_csv(times_csv, images) if times_csv else [time_from_name(p) for p in images]
    if any(t < 0 for t in times):
        raise InputError("times", min(times), "non-negative image times")
    if len(set(times)) != len(times):
        raise InputError("times", times, "a distinct time for each image")

    grays = [load_grayscale(p) for p in images]
    if pixel_size is not None:
        pixel = parse_pixel_size(pixel_size)
        reference_note = "given"
    else:
        known = parse_pixel_size(reference_width, "--reference-width")
        first = extract_profile(grays[0], 1.0, smoothing_px=smoothing_px, source=str(images[0]))
        pixel = known / silhouette_width_px(first)
        reference_note = f"silhouette width at the foot of {images[0].name} = {reference_width}"

    order = np.argsort(times)
    frames, overlays, rows, figures = [], [], [], []
    out_csv = Path(out_csv)
    if overlay_dir is None:
        overlay_dir = out_csv.parent / (out_csv.stem + "_overlays")
    overlay_dir = Path(overlay_dir)
    # every image is extracted before anything is written: a failure leaves an existing CSV as it was
    for k in order:
        result = extract_profile(grays[k], pixel, smoothing_px=smoothing_px, symmetrize=symmetrize, source=str(images[k]))
        rows.extend([f"{times[k]:.9g}", f"{r:.9g}", f"{z:.9g}"] for r, z in zip(result.r_m, result.z_m))
        figure = overlay_dir / f"{images[k].stem}_overlay.png"
        figures.append((grays[k], result, figure, f"{images[k].name}: t = {times[k]:g} s"))
        overlays.append(str(figure))
        frames.append({
            "image": str(images[k]), "time_s": times[k], "points": int(len(result.r_m)),
            "baseline_px": result.baseline_px, "axis_px": result.axis_px, "otsu_threshold": result.threshold,
            "height_m": result.height_m, "width_m": result.width_m,
        })
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["time_s", "r_m", "z_m"])
    writer.writerows(rows)
    write_text(out_csv, buffer.getvalue())

    def write_overlays():
        for gray, extraction, figure, title in figures:
            overlay_figure(gray, extraction, figure, title=title)

    if defer_overlays is None:
        write_overlays()
    else:
        defer_overlays(write_overlays)  # the caller writes them later (after printing the result)
    return {
        "out": str(out_csv), "images": len(images), "pixel_size_m": pixel,
        "pixel_size_source": reference_note, "frames": frames, "overlays": overlays,
    }
