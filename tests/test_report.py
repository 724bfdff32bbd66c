"""`dropswell report --quick`: every figure and table, numbers from the runs."""

import copy
import json

import pytest

from dropswell.cli import main
from dropswell.report.build import EXPERIMENTS, ReportOptions, Runs, statements


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    # level 2 behind the shapes keeps this smoke test at about a minute on 2 cores;
    # the full report (docs/validation.md) uses the FE
    code = main(["report", "--quick", "--model", "fv2d", "--out", str(out), "--json"])
    assert code == 0
    return out


def test_every_figure_and_table_is_produced(quick_report):
    result = json.loads((quick_report / "report.json").read_text())
    expected = {f"{e}_profiles" for e in EXPERIMENTS} | {f"{e}_side_views" for e in EXPERIMENTS} | {
        "cases_shapes", "cases_growth", "temporal_map", "geometric_map"}
    assert expected <= set(result["figures"])
    for path in result["figures"].values():
        assert (quick_report / "figures" / path.split("/")[-1]).stat().st_size > 10_000
    text = (quick_report / "validation.md").read_text()
    for name in expected:
        assert f"figures/{name}.png" in text
    assert not result["failed_runs"]
    statements_required = ["free-swelling J_eq", "first droplets absorbed", "case iii centre stretch",
                           "case iii max displacement", "case iv max displacement", "case v max stretch",
                           "case v imbibed", "shapes:", "saturates", "dissipate", "diffusion coefficient"]
    for phrase in statements_required:
        assert any(phrase in row["statement"] for row in result["statements"]), phrase
    from dropswell.report.records import MATERIALS

    # every experiment (the paper's model and as done) x every report material
    assert len(result["level0"]) == len(EXPERIMENTS) * len(MATERIALS)
    # the experiments' claims read both kinds of preset
    for preset in ("seed-cylinder", "phadnis-cylinder", "seed-disc", "phadnis-film"):
        assert any(f"({preset})" in row["statement"] for row in result["statements"]), preset


def test_table_numbers_come_from_the_runs(quick_report):
    """Rebuild the table from the stored runs, then from doctored runs: the
    numbers follow the records (nothing typed)."""
    from dropswell.report.build import compute_runs

    options = ReportOptions(quick=True, model="fv2d", regime_map=False, progress=False)
    runs, counts = compute_runs(quick_report / "report-runs" / "points-store", options)
    assert counts["computed"] == 0  # all reused from the store
    original = statements(runs, options)
    row = next(r for r in original if r["statement"] == "case iii max displacement (seed-cylinder)")
    record = runs.get("seed-cylinder", "published", "continuous")
    assert f"{record['summary']['max_displacement_m'] * 1e3:.3g} mm" in row["product"]

    doctored = Runs(copy.deepcopy(runs.records))
    doctored.get("seed-cylinder", "published", "continuous")["summary"]["max_displacement_m"] = 1.0e-3
    changed = next(r for r in statements(doctored, options)
                   if r["statement"] == "case iii max displacement (seed-cylinder)")
    assert "published/continuous: 1 mm" in changed["product"]
    assert changed["verdict"].startswith("published/continuous: agrees")


def test_each_agreement_rule_can_fail():
    """The table of claims' rules (dropswell.report.claims.Agreement), at and beyond their edges."""
    from dropswell.report.claims import Agreement

    assert Agreement("absolute", 1.5, 0.1).holds(1.6) and not Agreement("absolute", 1.5, 0.1).holds(1.61)
    assert Agreement("relative", 1e-3, 0.2).holds(0.8e-3) and not Agreement("relative", 1e-3, 0.2).holds(0.79e-3)
    assert Agreement("interval", (12.0, 15.0)).holds(12.0) and not Agreement("interval", (12.0, 15.0)).holds(15.1)
    # an interval value must lie inside the paper's interval as a whole
    assert not Agreement("interval", (2.6e-9, 7e-9)).holds((2.0e-9, 5e-9))
    assert Agreement("below", 0.05).holds(0.049) and not Agreement("below", 0.05).holds(0.05)
    assert Agreement("not below", 0.05).holds(0.05) and not Agreement("not below", 0.05).holds(0.049)
    assert Agreement("equal", "cap").holds("cap") and not Agreement("equal", "cap").holds("mesa")
    assert Agreement("absolute", 1.5, 0.1).text() == "1.5 ± 0.1"


def test_claims_without_runs_say_no_result():
    """A missing run is 'no result', never a verdict (claims that read only the material still judge)."""
    from dropswell.report.claims import CLAIMS, statements

    rows = statements(Runs(), ("published",), ("continuous",))
    by_statement = {row["statement"]: row for row in rows}
    assert len(rows) == len(CLAIMS) + 1
    assert by_statement["case v max stretch (phadnis-film)"]["verdict"] == "published/continuous: no result"
    assert by_statement["shapes: case vi"]["verdict"] == "published/continuous: disagrees"  # "failed" is not "cap"
    assert by_statement["free-swelling J_eq"]["verdict"] == "published: disagrees"  # chi = 0.4: J_eq far above 2.71


def test_implied_diffusivity_is_not_applicable_with_a_flux_limited_surface(monkeypatch):
    """t_a = (v/(S sqrt D))^2 is the drained surface's law: not applicable to a flux-limited surface
    (a report material made here from the published set with a finite permeance)."""
    from dropswell.report import records as report_records
    from dropswell.report.claims import CLAIMS, statements
    from hierarchy import presets

    monkeypatch.setitem(presets.MATERIAL_PRESETS, "test-flux-limited",
                        {"description": "published with a finite surface permeance", "preset": "pdms33-hexane",
                         "surface_permeance": "5e-5 m/s"})
    monkeypatch.setitem(report_records.MATERIALS, "flux-limited", "test-flux-limited")
    claim = next(c for c in CLAIMS if c.statement.startswith("diffusion coefficient"))
    row = statements(Runs(), ("published", "flux-limited"), ("continuous",), claims=(claim,))[0]
    assert row["verdict"] == "published: agrees; flux-limited: not applicable"
    lo, hi = (float(x) for x in row["product"].split(";")[0].split(": ")[1].split(" ")[0].split("–"))
    assert 2.6e-9 <= lo < hi <= 7.0e-9  # the published set's S gives 4.0e-9 to 5.0e-9 for 12-15 s


def test_the_profile_grid_shares_its_axes_and_zooms_on_the_swollen_top(tmp_path, monkeypatch):
    """17db64f: each panel had its own y range (0-1.4 mm, 0.4-1.2 mm, ...), so the panels could not be
    compared by eye. Synthetic profiles whose rise grows with the time and the material."""
    import numpy as np

    from dropswell.report import build as report
    from dropswell.report.records import MATERIALS, nominal_diffusivity
    from hierarchy.case import read_case

    case = read_case("seed-disc")
    H, R = case.sample.thickness, case.sample.radius
    records = {}
    for k, material in enumerate(MATERIALS):
        for contact in report.CONTACTS:
            for D in (*report.BAND_DIFFUSIVITIES, nominal_diffusivity(material)):
                profiles = []
                for t in case.run.output_times:
                    r = np.linspace(0.0, R, 60)
                    rise = 1e-4 * (1 + k) * (t / 60.0) ** 0.5 * (D / 6.1e-9) ** 0.25
                    top = H + rise * (r < 5e-3)
                    profiles.append({"time_s": t, "r_m": np.concatenate([r, [R, R]]).tolist(),
                                     "z_m": np.concatenate([top, [H / 2, 0.0]]).tolist()})
                records[("seed-disc", material, contact, float(D))] = {"status": "ok", "profiles": profiles}
    made = []
    real = report.subplots
    monkeypatch.setattr(report, "subplots", lambda *a, **k: made.append(real(*a, **k)) or made[-1])
    report.plot_experiment_profiles(report.Runs(records), "seed-disc", report.ReportOptions(), tmp_path / "p.png")
    fig, axes = made[0]
    limits = {ax.get_ylim() for ax in axes.ravel()}
    assert len(limits) == 1 and len({ax.get_xlim() for ax in axes.ravel()}) == 1
    (lo, hi), = limits
    top = 1e3 * (H + 1e-4 * len(MATERIALS) * (7.0 ** 0.5) * (7.0e-9 / 6.1e-9) ** 0.25)  # the largest rise
    # the swollen top fills the panel: from a third of the largest rise below the as-made top
    assert hi == pytest.approx(top + 0.08 * (top - H * 1e3), rel=1e-9)
    assert lo == pytest.approx(H * 1e3 - (top - H * 1e3) / 3, rel=1e-9)
