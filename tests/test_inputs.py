"""Nothing silent, nothing lost: one regression test per input / data-safety defect
(issue "Nothing silent, nothing lost", defects 1-5, 9, 10, 12), plus the
self-validating case objects (Sample, Train, Case.replace)."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import sys
import textwrap
import tracemalloc

import numpy as np
import pytest

from dropswell.run import runner
from hierarchy.case import LIMITS, MAX_DROPLETS, Case, Sample, Train, case_warnings, read_case
from hierarchy.errors import InputError

sys.path.insert(0, os.path.dirname(__file__))
from cli_checks import STANDIN_MODEL, run_main  # noqa: E402


def write(path, text):
    path.write_text(textwrap.dedent(text))
    return path


# ---------------------------------------------------------------------------
# defect 1: unknown keys are rejected whatever the file's form
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("text, bad", [
    ('preset = "seed-disc"\n[trian]\ncount = 500\n', "trian"),  # the file: exit 0 before
    ('preset = "seed-disc"\ncolour = "red"\n', "colour"),
    ('preset = "seed-disc"\n[train]\ncuont = 500\n', "train.cuont"),
    ('preset = "seed-disc"\n[material]\nchii = 0.5\n', "material.chii"),
    ('[train]\npreset = "seed-disc"\ncuont = 5\n[sample]\npreset = "seed-disc"\n', "train.cuont"),
    ('[sample]\nradius = "5 mm"\nthickness = "1 mm"\n[train]\nperiod = "5 s"\ncount = 2\n[trian]\ncount = 3\n', "trian"),
])
def test_unknown_sections_and_keys_are_refused_in_every_form(tmp_path, capsys, text, bad):
    path = tmp_path / "case.toml"
    path.write_text(text)
    code, out, err = run_main(["classify", str(path)], capsys)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and f"error: {bad}:" in err
    assert "known" in err  # the known keys are listed
    if "." not in bad:
        assert "material" in err and "numerics" in err


# ---------------------------------------------------------------------------
# defect 2: a train that does not fit in the run never passes silently
# ---------------------------------------------------------------------------
def test_changed_train_keeps_every_droplet_and_the_post_train_time():
    base = read_case("seed-disc")
    slow = read_case("seed-disc", ["train.period=60"])
    assert slow.train.arrivals_until(slow.run.duration) == 28  # 8 of 28 before
    # seed-disc's own post-train time is 7 min - 28 x 15 s = 0; case-ii's is 20 min - 30 x 15 s = 750 s
    assert slow.run.duration == pytest.approx(28 * 60.0, rel=1e-12)
    ii = read_case("case-ii", ["train.period=60"])
    assert ii.run.duration == pytest.approx(30 * 60.0 + 750.0, rel=1e-12)
    assert case_warnings(slow) == [] and base.run.duration == 420.0  # unchanged train: unchanged duration
    # an explicit duration is kept, and the cut train is reported
    cut = read_case("seed-disc", ["train.period=60", "run.duration=7 min"])
    assert cut.run.duration == 420.0
    assert any("only 8 of 28 droplets" in w for w in case_warnings(cut))


def test_a_sweep_over_the_period_gives_every_point_the_full_train(tmp_path):
    from dropswell.sweeps import load_sweep

    sweep = load_sweep(write(tmp_path / "periods.toml", '''
        base = "seed-disc"
        model = "fv1d"
        [sweep]
        "train.period" = {start = "5 s", stop = "120 s", num = 6}
    '''))
    for point in sweep.points():
        train = point.case.train
        assert train.arrivals_until(point.case.run.duration) == train.count == 28
        assert point.case.run.duration >= train.end_time * (1 - 1e-12)
        # no droplet left out; a shorter run drops the preset's later output times, and says so
        assert all("were dropped" in w for w in case_warnings(point.case))


def test_dropped_droplets_warn_on_stderr_and_in_summary(tmp_path, capsys):
    args = ["--set", "train.contact=puddle", "--set", "train.count=4", "--set", "run.duration=20 s",
            "--set", 'run.output_times=["20 s"]']
    code, _, err = run_main(["classify", *args], capsys)
    assert code == 0 and "warning: only 2 of 4 droplets" in err
    code, _, err = run_main(["run", "--model", "fv1d", "--quiet", "--out", str(tmp_path), *args], capsys)
    assert code == 0 and "warning: only 2 of 4 droplets" in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert any("only 2 of 4 droplets" in w for w in summary["warnings"])
    assert summary["dispensed_volume_m3"] == pytest.approx(2e-8, rel=1e-12)  # what the warning says


# ---------------------------------------------------------------------------
# defect 3: plausibility limits, memory checked before allocating
# ---------------------------------------------------------------------------
def test_a_billion_droplets_is_refused_before_anything_is_allocated(capsys):
    tracemalloc.start()
    code, _, err = run_main(["classify", "--set", "train.count=1000000000"], capsys)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert code == 2 and "train.count" in err and str(MAX_DROPLETS) in err
    assert peak < 50e6  # the 8 GB list of the issue is never built (the parser itself needs a few MB)
    with pytest.raises(InputError, match="train.count"):
        Train(droplet_volume=1e-8, period=1.0, count=10 ** 9, footprint_radius=1e-3)


@pytest.mark.parametrize("value", ["1e-12 m", "402 m"])
def test_implausible_sizes_are_refused(capsys, value):
    code, _, err = run_main(["classify", "--set", f"sample.thickness={value}"], capsys)
    assert code == 2 and "sample.thickness" in err and "hard limits" in err and value in err


def test_unusual_values_are_accepted_with_a_warning(capsys):
    lo = LIMITS["sample.thickness"].usual[0]
    code, _, err = run_main(["classify", "--set", f"sample.thickness={lo / 2!r}"], capsys)
    assert code == 0 and "warning: sample.thickness" in err and "usual range" in err


def test_sample_and_train_validate_themselves():
    with pytest.raises(InputError, match="sample.radius"):
        Sample(radius=1e-12, thickness=1e-3)
    with pytest.raises(InputError, match="sample.bottom"):
        Sample(radius=1e-3, thickness=1e-3, bottom="glued")
    with pytest.raises(InputError, match="train.count"):
        Train(droplet_volume=1e-8, period=1.0, count=0, footprint_radius=1e-3)
    with pytest.raises(InputError, match="train.period"):
        Train(droplet_volume=1e-8, period=-1.0, count=3, footprint_radius=1e-3)


def test_case_replace_validates_parts_and_dotted_fields():
    case = read_case("seed-disc")
    ten = case.replace(train=case.train.replace(count=10))
    assert ten.train.count == 10 and ten.run == case.run and isinstance(ten, Case)
    dotted = case.replace(**{"train.count": 10, "sample.thickness": "2 mm", "material.chi": 0.5})
    assert dotted.train.count == 10 and dotted.sample.thickness == pytest.approx(2e-3, rel=1e-12)
    assert dotted.material.chi == 0.5 and case.material.chi == 0.4  # the original is unchanged
    with pytest.raises(InputError, match="train.count"):
        case.replace(**{"train.count": 0})
    with pytest.raises(InputError, match="train.footprint_radius"):  # 5 mm footprint on a 1 mm sample
        case.replace(sample=case.sample.replace(radius=1e-3))
    with pytest.raises(InputError, match="train.cuont"):
        case.replace(**{"train.cuont": 3})
    with pytest.raises(InputError, match="run.output_times"):
        case.replace(run=case.run.replace(duration=30.0))  # the 1-7 min output times no longer fit


# ---------------------------------------------------------------------------
# defects 4 and 5: outputs are atomic; unwritable paths are bad input
# ---------------------------------------------------------------------------
def _good_image(tmp_path):
    from skimage import io

    from dropswell.imaging import profiles as imaging

    r = np.concatenate([np.linspace(0, 6e-3, 200), np.full(50, 6e-3)])
    z = np.concatenate([np.full(200, 1.2e-3), np.linspace(1.2e-3, 0, 50)])
    image = imaging.render_backlit(r, z, 20e-6, (200, 800), blur_px=1.2, noise=0.03, seed=1)
    path = tmp_path / "frame_60s.png"
    io.imsave(path, (image * 255).astype(np.uint8), check_contrast=False)
    return path


def test_a_failed_profile_leaves_the_existing_csv_as_it_was(tmp_path, capsys):
    from skimage import io

    good = _good_image(tmp_path)
    out = tmp_path / "profiles.csv"
    assert run_main(["profile", str(good), "--pixel-size", "20 um", "--out", str(out)], capsys)[0] == 0
    before = out.read_bytes()
    assert before.count(b"\n") > 10
    # bright, with the substrate band but no silhouette: fails in the extraction, and first in time
    # order (t = 30 s), so the old code had already truncated the CSV to its header
    empty = np.full((200, 800), 230, dtype=np.uint8)
    empty[-25:] = 20
    blank = tmp_path / "frame_30s.png"
    io.imsave(blank, empty, check_contrast=False)
    code, _, err = run_main(["profile", str(blank), str(good), "--pixel-size", "20 um", "--out", str(out)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == before  # truncated to its header before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_unwritable_profile_output_is_bad_input(tmp_path, capsys):
    good = _good_image(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    code, _, err = run_main(["profile", str(good), "--pixel-size", "20 um", "--out", str(blocker / "x.csv")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    # overlays that cannot be written: the CSV and the printed result are there, exit 2
    out = tmp_path / "ok.csv"
    code, stdout, err = run_main(["profile", str(good), "--pixel-size", "20 um", "--out", str(out),
                                  "--overlay-dir", str(blocker), "--json"], capsys)
    assert code == 2 and json.loads(stdout)["out"] == str(out) and out.is_file()
    assert len(err.strip().splitlines()) == 1 and "result above" in err


def test_compare_prints_its_result_before_an_unwritable_figure_dir(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    r = np.linspace(0.0, 5e-3, 40)
    rows = "time_s,r_m,z_m\n" + "".join(f"60.0,{float(a)!r},{float(1.1e-3 - 10 * a * a)!r}\n" for a in r)
    (run_dir / "profiles.csv").write_text(rows)
    (tmp_path / "exp.csv").write_text(rows)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    code, stdout, err = run_main(["compare", str(tmp_path / "exp.csv"), str(run_dir), "--figure-dir", str(blocker),
                                  "--json"], capsys)
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert json.loads(stdout)["overall"]["rms_m"] == pytest.approx(0.0, abs=1e-12)  # identical profiles


# ---------------------------------------------------------------------------
# defect 9: one store, several sweeps; run directories of another run
# ---------------------------------------------------------------------------
STANDIN = STANDIN_MODEL


@pytest.fixture
def standin_model(tmp_path, monkeypatch):
    name = f"standin_inputs_{tmp_path.name[-12:].replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(STANDIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    return f"{name}:simulate"


def test_two_sweep_files_keep_two_datasets_in_one_store(tmp_path, standin_model, capsys):
    from dropswell.sweeps import open_dataset

    store = tmp_path / "store"
    for stem, periods in (("fast", '["5 s", "10 s"]'), ("slow", '["60 s", "90 s", "120 s"]')):
        write(tmp_path / f"{stem}.toml", f'''
            base = "seed-disc"
            model = "{standin_model}"
            [sweep]
            "train.period" = {periods}
        ''')
        code, _, err = run_main(["sweep", str(tmp_path / f"{stem}.toml"), "--out", str(store), "--workers", "1",
                                 "--quiet", "--allow-model", standin_model], capsys)
        assert code == 0, err
    fast, slow = open_dataset(store / "fast.nc"), open_dataset(store / "slow.nc")
    assert list(fast["train.period"].values) == [5.0, 10.0]  # not replaced by the second sweep
    assert list(slow["train.period"].values) == [60.0, 90.0, 120.0]


def test_a_busy_store_is_refused(tmp_path, standin_model, capsys):
    from dropswell.sweeps import Store

    sweep_file = write(tmp_path / "s.toml", f'''
        base = "seed-disc"
        model = "{standin_model}"
        [sweep]
        "train.period" = ["5 s"]
    ''')
    with Store(tmp_path / "store").lock():
        code, _, err = run_main(["sweep", str(sweep_file), "--out", str(tmp_path / "store"), "--quiet",
                                 "--allow-model", standin_model], capsys)
    assert code == 2 and "locked by pid" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "store" / "s.nc").exists()


def test_run_into_another_runs_directory_removes_its_files(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"model": "fv2d", "run_key": "another"}))
    (out / "fields.xdmf").write_text("<Xdmf/>")  # a 2-D model's field file
    (out / "fields.h5").write_bytes(b"\0")
    (out / "notes.txt").write_text("mine")  # not a run file: kept
    code, _, err = run_main(["run", "--model", "fv1d", "--quiet", "--out", str(out), "--set", "train.count=2",
                             "--set", "run.duration=30 s", "--set", 'run.output_times=["30 s"]'], capsys)
    assert code == 0 and "held another run" in err
    assert not (out / "fields.xdmf").exists() and not (out / "fields.h5").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["model"] == "fv1d"


# ---------------------------------------------------------------------------
# defect 10: instability shown and marked
# ---------------------------------------------------------------------------
@pytest.fixture
def fv1d_with(monkeypatch):
    """Replace a model by fv1d's real result, changed by ``edit(result)``."""
    from reduced import fv1d

    def install(model, edit):
        monkeypatch.setitem(runner.MODELS, model, lambda case, options=None: edit(fv1d.solve(case)))

    return install


def test_instability_is_warned_and_marks_later_outputs(tmp_path, capsys, fv1d_with):
    t_unstable = 10.0
    fv1d_with("fv1d", lambda r: dataclasses.replace(r, instability={"time_s": t_unstable, "kind": "drained tangent"}))
    # the calibrated material: the published one's skin creases at wetting, which would mark everything
    code, _, err = run_main(["run", "--model", "fv1d", "--quiet", "--out", str(tmp_path), "--set", "train.count=2",
                             "--set", "run.duration=30 s", "--set", 'run.output_times=["30 s"]',
                             "--set", 'material.preset="pdms33-hexane-calibrated"'], capsys)
    assert code == 0 and "warning: drained tangent at t = 10 s" in err and "not mesh-converged" in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["post_instability"] is True and summary["post_instability_from_s"] == t_unstable
    assert any("not mesh-converged" in w for w in summary["warnings"])
    with open(tmp_path / "timeseries.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:6] == ["time_s", "center_displacement_m", "max_displacement_m", "absorbed_volume_m3",
                                 "puddle_volume_m3", "wet"]
    for row in rows:
        assert int(row["post_instability"]) == (float(row["time_s"]) >= t_unstable), row
    assert {r["post_instability"] for r in rows} == {"0", "1"}


# ---------------------------------------------------------------------------
# defect 12: the smaller ones
# ---------------------------------------------------------------------------
def test_fv1d_timeseries_has_no_duplicated_rows_and_documented_origins(tmp_path, capsys):
    code, _, err = run_main(["run", "seed-disc", "--model", "fv1d", "--quiet", "--out", str(tmp_path),
                             "--set", "train.count=6"], capsys)
    assert code == 0, err
    lines = (tmp_path / "timeseries.csv").read_text().splitlines()[1:]
    assert len(lines) == len(set(lines)) and len(lines) > 6  # 33 of 124 rows were written twice
    # thickness_profiles: Z from the wetted top (J largest at Z = 0); profiles: z from the bottom
    with open(tmp_path / "thickness_profiles.csv") as handle:
        rows = [r for r in csv.DictReader(handle) if float(r["time_s"]) == 60.0]
    Z, J = np.array([float(r["Z_m"]) for r in rows]), np.array([float(r["J"]) for r in rows])
    assert Z.min() < 0.05e-3 and J[np.argmin(Z)] == J.max()
    with open(tmp_path / "profiles.csv") as handle:
        z = [float(r["z_m"]) for r in csv.DictReader(handle)]
    assert max(z) > 1e-3 and min(z) == pytest.approx(0.0, abs=1e-12)  # the bottom of the side wall
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "interface.md").read_text()
    assert "`Z` from the wetted top" in doc and "`z` from the sample's bottom" in doc


def test_classify_names_the_option_out_of_range(capsys):
    code, _, err = run_main(["classify", "--flooding-ratio", "-1"], capsys)
    assert code == 2 and "--flooding-ratio: got -1.0" in err and "quantized" not in err


def test_temperature_is_echoed_with_its_unit(capsys):
    code, _, err = run_main(["equilibrium", "--set", "material.temperature=-300 degC"], capsys)
    assert code == 2 and "got -300 degC (= -26.85 K)" in err


def test_footprint_defaults_to_the_smaller_of_the_preset_and_the_radius(capsys):
    case = read_case("seed-disc", ["sample.radius=1 mm"])
    assert case.train.footprint_radius == pytest.approx(1e-3, rel=1e-12)
    with pytest.raises(InputError, match="train.footprint_radius"):  # a footprint the user gave must fit
        read_case("seed-disc", ["sample.radius=1 mm", "train.footprint_radius=2 mm"])


def test_run_defaults_to_fv2d_and_names_the_model_first(tmp_path, capsys, fv1d_with):
    from dropswell.cli import build_parser

    assert build_parser().parse_args(["run"]).model == "fv2d"
    fv1d_with("fv2d", lambda r: dataclasses.replace(r, model="fv2d"))
    code, out, err = run_main(["run", "--out", str(tmp_path), "--set", "train.count=2", "--set", "run.duration=30 s",
                               "--set", 'run.output_times=["30 s"]'], capsys)
    assert code == 0
    assert out.splitlines()[0].startswith("model: fv2d (level 2")
    assert err.splitlines()[0].startswith("dropswell run: seed-disc with fv2d (level 2")
