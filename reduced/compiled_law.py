"""The constitutive functions of :mod:`hierarchy.constitutive`, compiled by numba,
once, for every compiled model (levels 1 and 2, bath uptake).

No physics is re-derived here. The functions of ``hierarchy.constitutive``
call each other (``lateral_effective_diffusivity`` calls
``lateral_chemical_potential_dJ``, which calls ``mixing_potential_dJ``...), and
numba can only call compiled functions from compiled code. So each function is
re-bound to a namespace whose names point at the *compiled* versions of its
callees, and then compiled with ``numba.njit(cache=True)``: the bytecode
compiled is exactly that of ``hierarchy/constitutive.py`` (``__code__`` is
shared, not copied from source).

Compilation is lazy (on first call) and cached on disk next to
``hierarchy/constitutive.py`` (numba's ``__pycache__``), so a second process
does not recompile.
"""

from __future__ import annotations

import hashlib
import os
import types
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from hierarchy import constitutive as _law
from hierarchy.material import (  # noqa: F401 (re-exported for the kernels)
    C_CHI, C_D, C_G, C_L0, C_OMEGA, C_RT, CONSTANT_NAMES,
)

# callees before callers
_ORDER = (
    "mixing_potential",
    "mixing_potential_dJ",
    "chemical_potential",
    "lateral_pressure",
    "lateral_nominal_stress",
    "lateral_nominal_stress_dlna",
    "lateral_chemical_potential",
    "lateral_chemical_potential_dJ",
    "lateral_effective_diffusivity",
    "_lateral_kirchhoff_antiderivative",
    "lateral_kirchhoff_potential",
    "mobility_factor",
    "mobility_factor_dJ",
    "radial_mobility",
    "radial_kirchhoff_potential",
    "vapour_flux",
    "vapour_flux_dmu",
)


def _compile_law():
    namespace = {"np": np, "__name__": _law.__name__}
    compiled = {}
    for name in _ORDER:
        original = getattr(_law, name)
        rebound = types.FunctionType(original.__code__, namespace, name, original.__defaults__, original.__closure__)
        rebound.__qualname__ = original.__qualname__
        rebound.__doc__ = original.__doc__
        jitted = numba.njit(cache=True, fastmath=False)(rebound)
        namespace[name] = jitted
        compiled[name] = jitted
    return compiled


COMPILED = _compile_law()  # name -> compiled function

lateral_chemical_potential = COMPILED["lateral_chemical_potential"]
lateral_effective_diffusivity = COMPILED["lateral_effective_diffusivity"]
lateral_kirchhoff_potential = COMPILED["lateral_kirchhoff_potential"]
lateral_chemical_potential_dJ = COMPILED["lateral_chemical_potential_dJ"]
mobility_factor = COMPILED["mobility_factor"]
mobility_factor_dJ = COMPILED["mobility_factor_dJ"]
radial_mobility = COMPILED["radial_mobility"]
radial_kirchhoff_potential = COMPILED["radial_kirchhoff_potential"]
vapour_flux = COMPILED["vapour_flux"]
vapour_flux_dmu = COMPILED["vapour_flux_dmu"]

J_FLOOR = 1.0 + 1e-12  # the dry state J = 1 is a log singularity of mu: every compiled J stays above

# ---------------------------------------------------------------------------
# the kernels' constants, by name
# ---------------------------------------------------------------------------
class KernelConstants(NamedTuple):
    """What every compiled model reads of the material, the model forms and the gas, by name
    (numba types a named tuple, so ``c.mobility_exponent`` in a kernel is the case's
    ``material.mobility_exponent``): the material's six (``Material.constants()``,
    :data:`hierarchy.material.CONSTANT_NAMES`); the exponent of the exponential mobility law
    (docs/theory.md, "Mobility laws"; 0: the Hong law); ``permeance = J0 k_s / RT``, the wetted
    surface's inflow per reference area and unit potential drop (``inf``: drained, see
    :func:`robin_surface`); the gas around the sample (docs/theory.md, "Ambient vapour and
    evaporation"): ``vapour = J0 k_v``, a dry surface's inflow per reference area and unit
    activity difference in the kernels' ``h dJ/dt`` units (0: dry surfaces insulated),
    ``activity = a``, ``evaporation = k_v (1 - a)``, a puddle's loss per current wetted area
    (m/s); and at level 2, with a finite permeance, each boundary face's ``J0 k_s area / RT``
    (``face_permeance``, empty otherwise)."""

    chi: float
    G: float
    RT: float
    omega: float
    l0: float
    D: float
    mobility_exponent: float
    permeance: float
    vapour: float
    activity: float
    evaporation: float
    face_permeance: np.ndarray


class SurfaceFace(NamedTuple):
    """A boundary face as its surface state (:func:`surface_state`) sees it: the half-cell
    transmissibility ``T`` between the cell and the surface, the direction of its normal
    (``AXIAL``, ``RADIAL``), and the radial stretch ``a_r`` and the lateral stretch ``a`` on it."""
    T: float
    direction: int
    a_r: float
    a: float


N_MATERIAL_CONSTANTS = len(CONSTANT_NAMES)  # chi .. D


def model_constants(material_constants, mobility_exponent: float, permeance: float, vapour: float = 0.0,
                    activity: float = 0.0, evaporation: float = 0.0,
                    face_permeance: np.ndarray | None = None) -> KernelConstants:
    """The :class:`KernelConstants` of ``Material.constants()`` (``[chi, G, RT, Omega, l0, D]``) and the
    model forms and gas (float64 each)."""
    material = np.asarray(material_constants, dtype=np.float64)
    if material.shape != (N_MATERIAL_CONSTANTS,):
        raise ValueError(f"material_constants: {material.shape} entries, expected the {N_MATERIAL_CONSTANTS} of "
                         "Material.constants()")
    faces = np.zeros(0) if face_permeance is None else np.ascontiguousarray(face_permeance, dtype=np.float64)
    return KernelConstants(*(float(x) for x in material), float(mobility_exponent), float(permeance), float(vapour),
                           float(activity), float(evaporation), faces)


def permeance_coefficient(J0: float, surface_permeance: float, RT: float) -> float:
    """``J0 k_s / RT``: the inflow (in the kernels' ``h dJ/dt`` units, per reference
    area) per J/mol of potential drop across the wetted surface; ``inf`` when drained."""
    if np.isinf(surface_permeance):
        return np.inf
    return float(J0) * float(surface_permeance) / float(RT)


@numba.njit(cache=True)
def face_mobility(Ja, Jb, beta):
    """The mobility factor on a face between states ``Ja`` and ``Jb``: the
    arithmetic mean of ``exp(beta phi)`` (second order; exactly 1 for
    ``beta = 0``, so the Hong law keeps today's fluxes bit for bit) and its
    derivatives in ``Ja`` and ``Jb``. The face flux is this factor times the
    Hong-law Kirchhoff difference (docs/theory.md, "Mobility laws")."""
    if beta == 0.0:
        return 1.0, 0.0, 0.0
    fa = mobility_factor(Ja, beta)
    fb = mobility_factor(Jb, beta)
    # d/dJ exp(beta phi) = (beta/J^2) exp(beta phi) (hierarchy.constitutive.mobility_factor_dJ),
    # from the factor already computed: two exponentials per face instead of four
    return 0.5 * (fa + fb), 0.5 * fa * beta / (Ja * Ja), 0.5 * fb * beta / (Jb * Jb)


@numba.njit(cache=True)
def illinois_bracket(x, fx, a, fa, b, fb, side):
    """The bracket update of Illinois false position (regula falsi with the
    stalled end's value halved), for every compiled root search: the root lies
    between ``a`` (where ``f > 0``) and ``b`` (``f <= 0``); ``x`` with value
    ``fx`` replaces the end of its sign, and when the same end has been replaced
    twice in a row the other end's value is halved. ``side``: which end moved
    last (1: ``a``, -1: ``b``, 0: none yet). Returns ``(a, fa, b, fb, side)``."""
    if fx > 0.0:
        a, fa = x, fx
        if side == 1:
            fb *= 0.5
        side = 1
    else:
        b, fb = x, fx
        if side == -1:
            fa *= 0.5
        side = -1
    return a, fa, b, fb, side


# the direction of a face (level 2's RADIAL / AXIAL: the side wall / the top) and the law of a
# surface's inflow (:func:`surface_exchange`)
RADIAL, AXIAL = 0, 1
ROBIN, VAPOUR = 0, 1


@numba.njit(cache=True)
def transport_potential(J, direction, a_r, a, chi, G, RT, omega, D):
    """``(Phi, dPhi/dJ)`` across a face of ``direction`` of a cell with radial stretch
    ``a_r`` and lateral stretch ``a`` (the laterally constrained law at stretch ``a``
    on an axial face; the radial Kirchhoff potential on a radial one)."""
    if direction == RADIAL:
        return (radial_kirchhoff_potential(J, chi, G, RT, omega, a_r, a, D),
                radial_mobility(J, chi, G, RT, omega, a_r, a, D))
    return lateral_kirchhoff_potential(J, chi, G, RT, omega, a, D), lateral_effective_diffusivity(J, chi, G, RT, omega, a, D)


@numba.njit(cache=True)
def surface_exchange(mu, law, K, target, RT):
    """A surface's inflow ``S`` at surface potential ``mu`` and ``dS/dmu``:
    ``ROBIN``, the wetted surface with a finite permeance, ``K (mu_ext - mu)``
    (``target = mu_ext``); ``VAPOUR``, the dry surface in a gas of activity
    ``target``, :func:`hierarchy.constitutive.vapour_flux` with ``k_v = K``."""
    if law == ROBIN:
        return K * (target - mu), -K
    return vapour_flux(mu, RT, target, K), vapour_flux_dmu(mu, RT, target, K)


@numba.njit(cache=True)
def surface_state(Jc, lo, hi, face, law, K, target, c, guess):
    """Surface state of a boundary ``face`` (a :class:`SurfaceFace`) whose inflow is limited by
    the surface (docs/theory.md, "Surface permeance" and "Ambient vapour and evaporation"):
    the face between a cell (``Jc``) and the surface carries
    ``F = T w (Phi(J_s) - Phi(Jc))`` into the cell (the half-cell Kirchhoff flux
    of the face's ``direction``, ``w`` :func:`face_mobility`), and the surface lets
    in ``F = S(mu(J_s))`` (:func:`surface_exchange` of ``law``, ``K``, ``target``).
    ``mu``: the laterally constrained law at lateral stretch ``a``; the material and the
    mobility exponent are those of ``c`` (:class:`KernelConstants`).

    ``J_s`` lies in the bracket ``(lo, hi)`` (the mismatch ``g`` below changes
    sign there and increases with ``J_s``): safeguarded Newton on it.
    Returns ``(J_s, F, dF/dJc)``, the derivative implicit: ``g(J_s(Jc), Jc) = 0``.
    """
    T, direction, a_r, a = face
    chi, G, RT, omega, D, beta = c.chi, c.G, c.RT, c.omega, c.D, c.mobility_exponent
    phic, deffc = transport_potential(Jc, direction, a_r, a, chi, G, RT, omega, D)
    Js = guess
    if not (Js > lo and Js < hi):
        Js = 0.5 * (lo + hi)
    gs = 1.0
    gc = 0.0
    mus_dJ = 0.0
    dS = 0.0
    for _ in range(100):
        w, dwc, dws = face_mobility(Jc, Js, beta)
        phis, deffs = transport_potential(Js, direction, a_r, a, chi, G, RT, omega, D)
        dphi = phis - phic
        mus_dJ = lateral_chemical_potential_dJ(Js, chi, G, RT, omega, a)
        S, dS = surface_exchange(lateral_chemical_potential(Js, chi, G, RT, omega, a), law, K, target, RT)
        g = T * w * dphi - S
        gs = T * (w * deffs + dws * dphi) - dS * mus_dJ
        gc = T * (dwc * dphi - w * deffc)
        if g > 0.0:
            hi = Js
        else:
            lo = Js
        step = g / gs if gs > 0.0 else 0.0
        Jn = Js - step
        if not (gs > 0.0 and Jn > lo and Jn < hi):
            Jn = 0.5 * (lo + hi)
        if abs(Jn - Js) <= 1e-15 * Js or hi - lo <= 1e-15 * Js:
            Js = Jn
            break
        Js = Jn
    F, _ = surface_exchange(lateral_chemical_potential(Js, chi, G, RT, omega, a), law, K, target, RT)
    # implicit derivative: g(J_s(Jc), Jc) = 0
    dF = -dS * mus_dJ * gc / gs
    return Js, F, dF


@numba.njit(cache=True)
def robin_surface(Jc, Jext, T, K, a, c, guess):
    """Surface state of a wetted top face with a finite permeance (docs/theory.md,
    "Surface permeance"): :func:`surface_state` with the inflow
    ``K (mu_ext - mu(J_s))``, ``mu_ext = mu(Jext)`` (``Jext`` the drained
    surface value, ``mu(Jext) = 0`` for pure solvent once the wetting ramp is
    over); ``J_s`` lies between ``Jc`` and ``Jext``; ``T``: the half-cell transmissibility of the
    axial face, ``a``: the lateral stretch on it. Returns ``(J_s, F, dF/dJc)``.
    """
    if Jext == Jc:
        return Jc, 0.0, 0.0
    mu_ext = lateral_chemical_potential(Jext, c.chi, c.G, c.RT, c.omega, a)
    return surface_state(Jc, min(Jc, Jext), max(Jc, Jext), SurfaceFace(T, AXIAL, a, a), ROBIN, K, mu_ext, c, guess)


@numba.njit(cache=True)
def vapour_surface(Jc, Jwet, face, K, activity, c, guess):
    """Surface state of a dry free ``face`` (:class:`SurfaceFace`) in a gas of solvent ``activity`` (docs/theory.md,
    "Ambient vapour and evaporation"): :func:`surface_state` with the inflow
    ``K (a - exp(mu(J_s)/RT))`` (``K = J0 k_v`` times the face's current area,
    in the kernels' ``h dJ/dt`` units). The mismatch at ``J_s = Jc`` tells the
    way: uptake (the gas richer than the cell) puts ``J_s`` between ``Jc`` and
    ``Jwet`` (``mu(Jwet) = 0``, the most a gas of ``a <= 1`` reaches), drying
    between the dry state and ``Jc``. Returns ``(J_s, F, dF/dJc)``."""
    mu_c = lateral_chemical_potential(Jc, c.chi, c.G, c.RT, c.omega, face.a)
    uptake = vapour_flux(mu_c, c.RT, activity, K)
    if uptake == 0.0:
        return Jc, 0.0, 0.0
    if uptake > 0.0:
        lo, hi = Jc, max(Jwet, Jc)
    else:
        lo, hi = J_FLOOR, Jc
    return surface_state(Jc, lo, hi, face, VAPOUR, K, activity, c, guess)
def kernel_cache_directory(kernel: Path) -> Path | None:
    """Where numba keeps the compiled functions of ``kernel`` (its locators' order): beside it
    (``__pycache__``) if that can be written, else in numba's user-wide cache; in ``NUMBA_CACHE_DIR``
    when that is the fallback of :mod:`reduced` (None for a ``NUMBA_CACHE_DIR`` of the user's)."""
    from numba.core.caching import _CacheLocator  # noqa: PLC0415
    from numba.misc.appdirs import AppDirs  # noqa: PLC0415

    from hierarchy.disk_cache import unwritable  # noqa: PLC0415

    from . import KERNEL_CACHE_PREFIX  # noqa: PLC0415

    try:
        subpath = _CacheLocator.get_suitable_cache_subpath(str(kernel))
    except AttributeError:  # pragma: no cover - another numba layout: leave its cache alone
        return None
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen:
        return Path(chosen) / subpath if Path(chosen).name.startswith(KERNEL_CACHE_PREFIX) else None
    in_tree = kernel.parent / "__pycache__"
    if not unwritable(in_tree):
        return in_tree
    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir) / subpath


def invalidate_stale_cache(kernel_file: str, *depends: str) -> None:
    """Delete numba's cached kernels of ``kernel_file`` if ``hierarchy/constitutive.py``
    (or one of the other compiled modules ``depends`` the kernels call) changed
    since they were compiled.

    numba keys a cached function on its own source file only; kernels that call
    the constitutive functions inline them, so an edit of the law would
    otherwise leave stale physics in the cache. The source hash of the law (and
    of ``depends``) is kept in a stamp file next to the cache: the one numba
    uses (:func:`kernel_cache_directory`; with a ``NUMBA_CACHE_DIR`` of the
    user's the caller owns the cache).
    """
    kernel = Path(kernel_file)
    cache_dir = kernel_cache_directory(kernel)
    if cache_dir is None:
        return
    try:
        sources = hashlib.sha256(Path(_law.__file__).read_bytes())
        sources.update(Path(__file__).read_bytes())  # the helpers below the law, inlined too
        for path in depends:
            sources.update(Path(path).read_bytes())
        digest = sources.hexdigest()[:20]
        stamp = cache_dir / f"{kernel.stem}.law-hash"
        if stamp.exists() and stamp.read_text().strip() == digest:
            return
        for cached in cache_dir.glob(f"{kernel.stem}.*.nb[ic]"):
            cached.unlink(missing_ok=True)
        cache_dir.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # read-only install: numba falls back to its user cache dir
        pass
