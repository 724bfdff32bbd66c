"""Level 3 (fullfe): whole runs on small meshes (fast versions).

The laterally constrained column (side roller, whole top wet, continuous
contact) with the calibrated material (lateral J_s = 2.39, just below the
creasing threshold ~2.4): level 1 (reduced.fv1d), the early similarity
solution, the solvent balance, scale invariance, resume. Solver trouble: a
clear SolverError (partial state, time reached) after the cut-backs. The
published material's column is in tests/test_fe_slow.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fullfe
from hierarchy.case import read_case
from hierarchy.errors import SolverError
from hierarchy.results import RunOptions
from hierarchy.sorption import similarity_solution

CALIBRATED = 'material.preset="pdms33-hexane-calibrated"'
COLUMN = [CALIBRATED, "sample.side=roller", "numerics.resolution=0.5"]


def _column(duration="60 s", outputs=("10 s", "60 s"), extra=(), same_ramp=False):
    out = "[" + ",".join(f"'{t}'" for t in outputs) + "]"
    overrides = [*COLUMN, f"run.duration={duration}", f"run.output_times={out}", *extra]
    if same_ramp:
        # the FE's default wetting ramp, written into the case so that level 1
        # ramps its surface J over the same time (the FE ramps mu so that the
        # constrained J_lat(mu) is linear in time: the same boundary data)
        from fullfe.boundary import ramp_time

        overrides.append(f"numerics.wet_ramp_time={ramp_time(read_case('seed-cylinder', overrides))!r} s")
    return read_case("seed-cylinder", overrides)


@pytest.fixture(scope="module")
def column_run():
    case = _column(outputs=("1 s", "10 s", "60 s"), same_ramp=True)
    return case, fullfe.solve(case)


def _at(result, t):
    i = int(np.argmin(np.abs(result.times - t)))
    assert abs(result.times[i] - t) < 1e-9 * max(1.0, t)
    return i


def test_column_mass_balance_and_bounds(column_run):
    case, res = column_run
    # continuous contact: absorbed volume (from J) against the time integral
    # of the Dirichlet reaction; the TR-BDF2 stages telescope exactly
    assert res.mass_balance_error < 1e-6
    assert res.completed and res.instability is None
    J_s = 2.3891543116664025
    assert case.material.reference_swelling * (1 - 1e-3) < res.final_min_J
    assert res.final_max_J < J_s * 1.01


def test_column_max_displacement_matches_level1(column_run):
    from reduced import fv1d

    case, res = column_run
    ref = fv1d.solve(case, RunOptions())
    for t in (1.0, 10.0, 60.0):
        fe = res.max_displacement[_at(res, t)]
        level1 = ref.center_displacement[_at(ref, t)]
        # measured 2026-12-14 at resolution 0.5: +3.1% at 1 s (two ramp times:
        # the coarse test mesh), +0.2% at 10 s, -0.2% at 60 s; at the default
        # resolution 1: +0.7%, -0.4%, -0.5% (docs/parts/fe.md)
        tolerance = 0.05 if t < 5 else 0.01
        assert fe == pytest.approx(level1, rel=tolerance), t


def test_column_top_stays_flat_and_matches_level1_on_the_axis(column_run):
    """Q2/Q1 on the tensor-product mesh reproduces the r-independent column
    (the triangle mesh's diagonal broke the symmetry: a ~1% zig-zag)."""
    from reduced import fv1d

    case, res = column_run
    ref = fv1d.solve(case, RunOptions())
    for t in (10.0, 60.0):
        i = _at(res, t)
        assert res.center_displacement[i] == pytest.approx(res.max_displacement[i], rel=1e-9)
        assert res.center_displacement[i] == pytest.approx(ref.center_displacement[_at(ref, t)], rel=0.01)


def test_viscous_regularisation_changes_the_column_little(column_run, monkeypatch):
    import fullfe.problem

    case, res = column_run
    monkeypatch.setattr(fullfe.problem, "VISCOUS_FRACTION", 0.0)
    plain = fullfe.solve(case)
    assert plain.diagnostics["viscous_time_s"] == 0.0
    i, j = _at(res, 60.0), _at(plain, 60.0)
    # measured 2026-12-14 (Q2/Q1): +0.03% on both at 60 s
    assert res.max_displacement[i] == pytest.approx(plain.max_displacement[j], rel=5e-3)
    assert res.absorbed_volume[i] == pytest.approx(plain.absorbed_volume[j], rel=5e-3)


def test_column_early_uptake_follows_similarity_solution(column_run):
    case, res = column_run
    m = case.material
    S = similarity_solution(m).sorptivity
    area = math.pi * case.sample.radius ** 2
    ramp = res.diagnostics["wet_ramp_time_s"]
    for t in (10.0, 60.0):
        # a linear ramp of the surface mu delays the uptake by about half the
        # ramp; the front (~0.6 mm at 60 s) is far from the bottom (12.5 mm)
        expected = S * math.sqrt(m.diffusivity * (t - 0.5 * ramp)) * area
        # measured at resolution 0.5: -1.8% at 10 s; level 1 itself is -0.9% / -0.4%
        # below S sqrt(D t) at 10 / 60 s (its own start-up); the FE deficit shrinks
        # with refinement (docs/parts/fe.md)
        assert res.absorbed_volume[_at(res, t)] == pytest.approx(expected, rel=0.025), t


def test_scale_invariance():
    base = _column(duration="4 s", outputs=("2 s", "4 s"))
    scaled = read_case("seed-cylinder", [
        *COLUMN, "sample.radius=10 mm", "sample.thickness=25 mm", "train.footprint_radius=10 mm",
        "train.droplet_volume=80 uL", "train.period=70.4 s", "run.duration=16 s", "run.output_times=['8 s','16 s']",
    ])
    a = fullfe.solve(base)
    b = fullfe.solve(scaled)
    assert a.steps == b.steps
    for t in (2.0, 4.0):
        ia, ib = _at(a, t), _at(b, 4 * t)
        assert b.max_displacement[ib] / 2 == pytest.approx(a.max_displacement[ia], rel=1e-4)
        assert b.center_displacement[ib] / 2 == pytest.approx(a.center_displacement[ia], rel=1e-4)
        assert b.absorbed_volume[ib] / 8 == pytest.approx(a.absorbed_volume[ia], rel=1e-4)


class _Killed(Exception):
    pass


def test_resume_gives_the_same_summary():
    case = _column(duration="4 s", outputs=("1 s", "2 s", "4 s"))
    full = fullfe.solve(case)
    store = {}

    def save(state):
        store["last"] = state

    def kill_after_half(t, t_end):
        if t > 0.6 * t_end:
            raise _Killed

    with pytest.raises(_Killed):
        fullfe.solve(case, RunOptions(save_checkpoint=save, checkpoint_interval_s=0.0, progress=kill_after_half))
    # a checkpoint from the middle of the run (TR-BDF2's steps here: 2 s -> 4 s is one step)
    assert 0.25 * case.run.duration <= store["last"]["state"]["step"]["t"] < case.run.duration
    resumed = fullfe.solve(case, RunOptions(resume=True, load_checkpoint=lambda: store["last"], save_checkpoint=save))
    for name in ("center_displacement", "max_displacement", "absorbed_volume"):
        assert getattr(resumed, name)[-1] == pytest.approx(getattr(full, name)[-1], rel=1e-8, abs=1e-20)
    assert resumed.steps == full.steps
    assert resumed.final_mean_J == pytest.approx(full.final_mean_J, rel=1e-8)
    assert set(resumed.profiles) == set(full.profiles)


def test_newton_failure_stops_with_solver_error_and_partial_state(monkeypatch):
    """Solver trouble: cut back MAX_CUTS times, then SolverError with the time
    reached and the last good state (forced here by allowing one Newton
    iteration, after the first accepted steps)."""
    import fullfe.newton
    import fullfe.solver

    case = _column(duration="4 s", outputs=("2 s", "4 s"))
    original = fullfe.solver.solve_stage

    def failing_after_a_while(disc, x, *args, **kwargs):
        if failing_after_a_while.calls > 20:
            monkeypatch.setattr(fullfe.newton, "MAX_ITERATIONS", 1)
            monkeypatch.setattr(fullfe.newton, "STEP_TOLERANCE", 0.0)
        failing_after_a_while.calls += 1
        return original(disc, x, *args, **kwargs)

    failing_after_a_while.calls = 0
    monkeypatch.setattr(fullfe.solver, "solve_stage", failing_after_a_while)
    with pytest.raises(SolverError) as info:
        fullfe.solve(case)
    error = info.value
    assert 0 < error.time_reached < 4.0
    partial = error.state
    assert partial is not None and not partial.completed
    assert partial.instability is not None and partial.instability["kind"] == "Newton stall"
    assert partial.instability["time_s"] == pytest.approx(error.time_reached)
    assert partial.times[-1] == pytest.approx(error.time_reached)
    assert partial.mass_balance_error < 1e-6
    assert f"Newton failed {fullfe.solver.MAX_CUTS} times" in str(error)


def test_free_swelling_in_a_bath_reaches_closed_form():
    from hierarchy.equilibrium import equilibrium_swelling

    case = read_case("seed-cylinder", [
        CALIBRATED, "numerics.resolution=0.5", "sample.radius=1 mm", "sample.thickness=1 mm",
        "train.footprint_radius=1 mm", 'train.contact="bath"', "train.count=1", "train.period=30000 s",
        "run.duration=30000 s", "run.output_times=[]",
    ])
    res = fullfe.solve(case)
    J_free = equilibrium_swelling(case.material, "free")
    assert res.final_mean_J == pytest.approx(J_free, rel=5e-3)  # measured: 1e-6
    assert (res.final_max_J - res.final_min_J) / res.final_mean_J < 1e-3  # uniform (measured 3e-6)
    assert res.mass_balance_error < 1e-6
    # stress-free uniform swelling: top displacement = (J/J0)^(1/3) - 1 of the thickness, flat
    stretch = (J_free / case.material.reference_swelling) ** (1 / 3)
    assert res.center_displacement[-1] == pytest.approx((stretch - 1) * case.sample.thickness, rel=5e-3)
    assert res.max_displacement[-1] == pytest.approx(res.center_displacement[-1], rel=1e-3)
    assert res.shape == "uniform"


def _coarse_cylinder():
    """A mesh that builds in about a second: the checkpoint is refused before any step."""
    return read_case("seed-cylinder", ["numerics.resolution=0.15", "run.duration=4 s", "run.output_times=['4 s']"])


def test_checkpoint_of_another_format_version_is_refused():
    """A checkpoint of the untyped layout (format "fullfe-2") or of another
    version is refused with a message that says both versions and what to do,
    not resumed from (nor silently restarted)."""
    from fullfe.state import CHECKPOINT_VERSION
    from hierarchy.errors import CheckpointError, InputError

    case = _coarse_cylinder()
    old = {"format": "fullfe-2", "case": case.to_dict(), "state": {"t": 1.0, "x": np.zeros(3), "rows": []}}
    with pytest.raises(CheckpointError) as info:
        fullfe.solve(case, RunOptions(resume=True, load_checkpoint=lambda: old))
    message = str(info.value)
    assert isinstance(info.value, InputError)  # exit status 2 from the command line
    assert f"format version 2; this dropswell reads format version {CHECKPOINT_VERSION}" in message
    assert "delete it or run without --resume" in message

    stored = {}
    fullfe.solve(case, RunOptions(save_checkpoint=lambda state: stored.setdefault("first", state)))
    assert stored["first"]["version"] == CHECKPOINT_VERSION
    future = dict(stored["first"], version=CHECKPOINT_VERSION + 1)
    with pytest.raises(CheckpointError, match=f"format version {CHECKPOINT_VERSION + 1};"):
        fullfe.solve(case, RunOptions(resume=True, load_checkpoint=lambda: future))


def test_cli_refuses_an_old_checkpoint_naming_the_file(tmp_path, capsys):
    """`dropswell run --resume` with a checkpoint of the old layout: one line
    naming the file and the versions, exit status 2."""
    import pickle

    from dropswell.run import runner
    from dropswell.cli import main

    overrides = ["numerics.resolution=0.15", "run.duration=4 s", "run.output_times=['4 s']"]
    case = read_case("seed-cylinder", overrides)
    path = tmp_path / runner.CHECKPOINT
    old = {"format": "fullfe-2", "case": case.to_dict(), "state": {"t": 1.0}}
    path.write_bytes(pickle.dumps({"key": runner.case_hash(case, "fe"), "state": old}))
    args = ["run", "seed-cylinder", "--model", "fe", "--out", str(tmp_path), "--resume", "--quiet"]
    for item in overrides:
        args += ["--set", item]
    assert main(args) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "warning:" not in line]  # the case's warnings
    assert len(lines) == 1
    err = lines[0]
    assert str(path) in err and "format version 2" in err
    assert "delete it or run without --resume" in err and "Traceback" not in err
    assert path.exists()  # refused, not consumed
