"""Discrete u–mu equations on the axisymmetric section: residual and exact Jacobian.

Formulation (docs/parts/fe.md has the derivation):

* unknowns: displacement ``u`` relative to the stress-free pre-swollen
  reference state (Taylor–Hood Q2, vector) and ``m = mu / RT`` (Q1), on the
  tensor-product quadrilateral mesh (fullfe.mesh), 3x3 Gauss points;
  lengths are in units of the sample thickness, time ``tau = t D / L^2``,
  stresses in units of ``G``.
* kinematics: ``F_ref = I + Grad u`` with the axisymmetric components
  ``[rr, rz, zr, zz, tt]`` (``F_tt = 1 + u_r / r``); the dry-referenced
  deformation gradient is ``F = l0 F_ref`` and ``J = det F`` is dry-referenced
  (``J = J0`` in the reference state).
* mechanics (per reference volume, the constant factor ``l0/J0`` dropped):
  ``R_u(v) = int P(F, mu) : dF_ref(v) 2 pi r dA`` with
  ``P/G = F + (W_vol'(J, mu)/G - 1/J) cof F`` (hierarchy.constitutive:
  ``volumetric_energy_dJ``).
* solvent balance (per reference volume, divided by ``Omega J0`` so that a
  row sum is a solvent volume rate):
  ``R_m(eta) = int [(J - J_old) / (J0 dtau) eta
  + ((J - 1)/J0) (C_ref^-1 Grad m) . Grad eta] 2 pi r dA``,
  which in a laterally constrained column reduces to level 1's
  ``dJ/dt = d/dZ(l0^2 D_eff dJ/dZ)``. With the exponential mobility law the
  mobility ``(J - 1)/J0`` is multiplied by
  ``hierarchy.constitutive.mobility_factor(J, beta) = exp(beta (1 - 1/J))``
  (its J-derivative is in the Jacobian); ``beta = 0`` is the Hong law to the bit.
* flux-limited wetted surface (finite ``material.surface_permeance`` k_s):
  :class:`WetSurface` adds the Robin term ``- Bi int (m_ext - m) (da/dA) eta
  2 pi r dS`` to the solvent rows, ``Bi = k_s L / D``, ``da/dA = F_tt |F_ref T|``
  the current-to-reference area ratio of the axisymmetric surface
  (= ``det F_ref |F_ref^-T N|``, Nanson), linearised in ``m`` and ``u``.

All constitutive numbers come from :mod:`hierarchy.constitutive`. Each basis is
built once; the per-quadrature-point arrays (``dF`` of every local shape
function, the weights ``2 pi r dx``) are precomputed; ``F``, ``J``, ``P`` and the
tangent are computed once per Newton iteration and contracted with einsum into
element matrices, scattered by a precomputed CSR map.

Why quadrilaterals: the triangles of a split tensor grid (P2/P1, used until
2026-12-14) break the r-symmetry through their diagonals. On the laterally
constrained column they gave a ~1% vertex/midside zig-zag of the top, and with
the published material the element-scale buckling of the wet skin that made
Newton stall at ~1 s without a viscous regularisation, and a corner fold that
absorbed 16% more than level 1. Q2/Q1 keeps an r-independent state exactly
r-independent and runs the published seed cases without regularisation.

Hoop terms: ``v_r / r`` is evaluated at the (interior) quadrature points only,
never at the axis, and the weight ``2 pi r`` multiplies every integrand, so the
hoop contribution ``P_tt v_r / r * r`` is regular.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from skfem import CellBasis, ElementQuad1, ElementQuad2, ElementVector

from hierarchy import constitutive as law

from . import kernels

if TYPE_CHECKING:
    from skfem import MeshQuad
    from skfem.mapping import MappingIsoparametric

    from hierarchy.material import Material

    from .mesh import SectionMesh

# 3x3 Gauss points: full integration of Q2 (2x2 leaves hourglass modes, which
# showed as spurious negative drained eigenvalues on the column)
INTORDER = 5
ADMISSIBLE_MARGIN = 1e-9  # J > 1 + this at every quadrature point
IDENTITY5 = np.array([1.0, 0.0, 0.0, 1.0, 1.0])
# the non-zero entries (k, l, component of F, sign) of d2J/dF2 for J = (F_rr F_zz - F_rz F_zr) F_tt,
# components [rr, rz, zr, zz, tt] = 0..4
HESSIAN_J = [(0, 3, 4, 1), (0, 4, 3, 1), (1, 2, 4, -1), (1, 4, 2, -1), (2, 1, 4, -1), (2, 4, 1, -1),
             (3, 0, 4, 1), (3, 4, 0, 1), (4, 0, 3, 1), (4, 1, 2, -1), (4, 2, 1, -1), (4, 3, 0, 1)]


@dataclass
class _Pointwise:
    """What the residual and the Jacobian share at the quadrature points (:meth:`Discretisation._pointwise`)."""

    F: np.ndarray  # dry-referenced F, (5, ne, nq)
    cof: np.ndarray  # its cofactor
    J: np.ndarray
    f: np.ndarray  # the reference-frame in-plane block F[:4] / l0
    s: np.ndarray  # W_vol'/G - 1/J
    d2W: np.ndarray  # W_vol''/G
    P: np.ndarray  # nominal stress / G (with the viscous term)
    Ci00: np.ndarray  # C^-1
    Ci01: np.ndarray
    Ci11: np.ndarray
    mob: np.ndarray  # the mobility and J0 times its J-derivative (a scalar for the Hong law)
    dmob: np.ndarray | float
    flux_r: np.ndarray  # C^-1 Grad m
    flux_z: np.ndarray
    rate: np.ndarray  # the storage rate (J - J_old) / (J0 dtau)
    dtau: float
    viscosity: float


class Condenser:
    """The free rows and columns of a matrix in the fixed CSR pattern, by a
    precomputed gather of its data (no fancy indexing per factorisation).

    :meth:`transposed_csc` returns the condensed matrix's CSR arrays read as
    CSC, i.e. its transpose: SuperLU factorises that, and ``solve(b, trans="T")``
    solves with the matrix itself (the pattern is structurally symmetric)."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, free: np.ndarray, n: int):
        position = np.full(n, -1, dtype=np.int64)
        position[free] = np.arange(free.size)
        rows = np.repeat(np.arange(n), np.diff(indptr))
        keep = (position[rows] >= 0) & (position[indices] >= 0)
        self.select = np.nonzero(keep)[0]
        self.indices = position[indices[keep]].astype(np.int32)
        counts = np.bincount(position[rows[keep]], minlength=free.size)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.size = free.size

    def transposed_csc(self, K: sp.csr_matrix) -> sp.csc_matrix:
        return sp.csc_matrix((K.data[self.select], self.indices, self.indptr), shape=(self.size, self.size))


class Discretisation:
    """Bases, precomputed quadrature arrays and the CSR scatter map."""

    def __init__(self, section: SectionMesh, material: Material):
        mesh = section.mesh
        self.section = section
        self.ubasis = CellBasis(mesh, ElementVector(ElementQuad2()), intorder=INTORDER)
        self.mbasis = CellBasis(mesh, ElementQuad1(), quadrature=self.ubasis.quadrature)
        ub, mb = self.ubasis, self.mbasis
        self.n_u = ub.N
        self.n_m = mb.N
        self.n = self.n_u + self.n_m
        r_q = ub.global_coordinates().value[0]  # (ne, nq), strictly inside the elements
        self.r_q = r_q
        self.weight = 2.0 * np.pi * r_q * ub.dx  # (ne, nq)
        # dF_ref of every local displacement shape function: (nu, 5, ne, nq), nu = 18
        B = []
        for phi in ub.basis:
            f = phi[0]
            B.append(np.stack([f.grad[0, 0], f.grad[0, 1], f.grad[1, 0], f.grad[1, 1], f.value[0] / r_q]))
        self.B = np.array(B)
        ne, nq = r_q.shape
        # layouts for the batched K_uu product: B as (ne, nq, 5, 18), (B w)^T as (ne, 18, nq*5)
        self._Bt = np.ascontiguousarray(self.B.transpose(2, 3, 1, 0))
        self._BwT = np.ascontiguousarray((self.B * self.weight).transpose(2, 0, 3, 1).reshape(ne, len(B), nq * 5))
        self.N = np.array([phi[0].value for phi in mb.basis])  # (4, ne, nq)
        self.G = np.array([phi[0].grad for phi in mb.basis])  # (4, 2, ne, nq)
        self.u_dofs = ub.element_dofs  # (18, ne)
        self.m_dofs = mb.element_dofs + self.n_u  # (4, ne)
        self._m_local = mb.element_dofs
        self.dofs = np.vstack([self.u_dofs, self.m_dofs])  # (nu + nm, ne)
        self.nu_loc, self.nm_loc = self.u_dofs.shape[0], self.m_dofs.shape[0]
        self._build_scatter()
        # element-major layouts for the compiled kernels (fullfe.kernels)
        self.compiled = True  # False: the numpy contractions (the reference the kernels are tested against)
        self._kB = np.ascontiguousarray(self.B.transpose(2, 3, 0, 1))  # (ne, nq, 18, 5)
        self._kN = np.ascontiguousarray(self.N.transpose(1, 2, 0))  # (ne, nq, 4)
        self._kBc, self._kidx = kernels.compress(self._kB)
        self._kG = np.ascontiguousarray(self.G.transpose(2, 3, 0, 1))  # (ne, nq, 4, 2)
        self._ku = np.ascontiguousarray(self.u_dofs.T).astype(np.int64)  # (ne, 18)
        self._km = np.ascontiguousarray(self.m_dofs.T).astype(np.int64)  # (ne, 4)
        nloc = self.dofs.shape[0]
        self._kslot = np.ascontiguousarray(self._slot.reshape(nloc, nloc, ne).transpose(2, 0, 1)).astype(np.int64)
        # dof bookkeeping
        self.u_component = np.empty(self.n_u, dtype=int)
        self.u_component[ub.nodal_dofs[0]] = 0
        self.u_component[ub.nodal_dofs[1]] = 1
        self.u_component[ub.facet_dofs[0]] = 0
        self.u_component[ub.facet_dofs[1]] = 1
        if ub.interior_dofs.size:
            self.u_component[ub.interior_dofs[0]] = 0
            self.u_component[ub.interior_dofs[1]] = 1
        self.u_location = ub.doflocs  # (2, n_u)
        self.m_location = mb.doflocs  # (2, n_m)
        # material constants
        self.chi = material.chi
        self.G_mod = material.shear_modulus
        self.RT = material.RT
        self.omega = material.molar_volume
        self.J0 = material.reference_swelling
        self.l0 = material.reference_stretch
        self.g = material.elastic_number  # Omega G / RT
        self.beta = material.mobility_exponent  # exponential mobility law (0: Hong)

    # ------------------------------------------------------------------ scatter
    def _build_scatter(self) -> None:
        d = self.dofs
        nloc, ne = d.shape
        rows = np.broadcast_to(d[:, None, :], (nloc, nloc, ne)).ravel()
        cols = np.broadcast_to(d[None, :, :], (nloc, nloc, ne)).ravel()
        key = rows.astype(np.int64) * self.n + cols
        unique, inverse = np.unique(key, return_inverse=True)
        self._slot = inverse
        self._keys = unique  # row * n + col of every stored entry, sorted (CSR order)
        self._indices = (unique % self.n).astype(np.int32)
        counts = np.bincount((unique // self.n).astype(np.int64), minlength=self.n)
        self._indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._nnz = unique.size

    def _matrix(self, Ke: np.ndarray) -> np.ndarray:
        """CSR data (in the fixed pattern) from element matrices ``Ke`` of shape (22, 22, ne)."""
        return np.bincount(self._slot, weights=Ke.ravel(), minlength=self._nnz)

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        """The matrix of ``data`` in the fixed pattern."""
        return sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))

    def slots(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Positions in the fixed CSR pattern of the entries ``(rows, cols)``
        (every pair must couple dofs of one element: a facet term's do)."""
        key = rows.astype(np.int64).ravel() * self.n + cols.astype(np.int64).ravel()
        pos = np.searchsorted(self._keys, key)
        if np.any(self._keys[np.minimum(pos, self._nnz - 1)] != key):
            raise ValueError("an entry outside the element pattern")
        return pos

    def condenser(self, free: np.ndarray) -> Condenser:
        """The gather of the free rows and columns from the fixed pattern (built once per ``free`` array)."""
        cache = self.__dict__.setdefault("_condensers", {})
        entry = cache.get(id(free))
        if entry is None or entry[0] is not free:
            entry = (free, Condenser(self._indptr, self._indices, free, self.n))
            cache[id(free)] = entry
        return entry[1]

    def storage(self, J: np.ndarray) -> np.ndarray:
        """``int (J/J0) eta_i 2 pi r dA`` for every mu dof (n_m,): the solvent
        volume per test function, whose sum is the absorbed volume plus the
        reference volume (the quantity the mass rows take the rate of)."""
        return np.bincount(self._m_local.ravel(), weights=np.einsum("ieq,eq->ie", self.N, J * self.weight / self.J0).ravel(),
                           minlength=self.n_m)

    # --------------------------------------------------------------- kinematics
    def deformation(self, x: np.ndarray) -> np.ndarray:
        """Dry-referenced ``F`` components (5, ne, nq) at the quadrature points."""
        if self.compiled:
            out = np.empty((5, *self.weight.shape))
            kernels.deformation(x, self._ku, self._kB, self.l0, out)
            return out
        u_loc = x[self.u_dofs]  # (18, ne)
        grad = np.einsum("bkeq,be->keq", self.B, u_loc)
        return self.l0 * (IDENTITY5[:, None, None] + grad)

    @staticmethod
    def jacobian_determinant(F: np.ndarray) -> np.ndarray:
        return (F[0] * F[3] - F[1] * F[2]) * F[4]

    def volume_ratio(self, x: np.ndarray) -> np.ndarray:
        """Dry-referenced ``J`` at the quadrature points."""
        return self.jacobian_determinant(self.deformation(x))

    def admissible(self, x: np.ndarray, margin: float = 1e-9) -> bool:  # the margin of assemble(check=True)
        """``J > 1`` (and positive in-plane and hoop stretches) at every quadrature point."""
        F = self.deformation(x)
        planar = F[0] * F[3] - F[1] * F[2]
        J = planar * F[4]
        return bool(np.all(planar > 0) and np.all(F[4] > 0) and np.all(J > 1.0 + margin))

    # -------------------------------------------------------------- integrals
    def absorbed_volume(self, J: np.ndarray) -> float:
        """Non-dimensional ``int (J - J0)/J0 dV`` over the reference volume."""
        return float(np.sum((J - self.J0) / self.J0 * self.weight))

    def volume_integral(self, values: np.ndarray) -> float:
        return float(np.sum(values * self.weight))

    # ------------------------------------------------------ residual, Jacobian
    def assemble(self, x: np.ndarray, J_old: np.ndarray, dtau: float, jacobian: bool = True,
                 F_old: np.ndarray | None = None, viscosity: float = 0.0, surface=None,
                 extra: np.ndarray | None = None, check: bool = False):
        """Residual (n,) and, if asked, the exact Jacobian (CSR n x n).

        ``surface``: the facet terms active now, each a pair ``(term, data)``
        (:class:`WetSurface` with the external ``mu/RT`` at every mu dof,
        :class:`VapourSurface` with the activity), one pair or a list, or None.

        ``J_old``: the dry ``J`` at the quadrature points that the storage
        rate is taken from, ``(J - J_old)/(J0 dtau)`` (a TR-BDF2 stage: the
        stage's combination of earlier levels; backward Euler: the previous level); ``dtau = inf``: no storage term. ``extra``: a constant vector
        added to the residual (the trapezoidal stage's flux at the start).
        ``viscosity`` (> 0 with ``F_old``): the optional regularising stress
        ``viscosity G (F - F_old)/l0`` (a Kelvin–Voigt-like damping of the
        deformation rate, ``viscosity`` = t_v over the stage's step).
        ``check``: return ``(None, None)`` for a state outside ``J > 1``
        (:meth:`admissible`, on the F computed here anyway).
        """
        surfaces = _surface_terms(surface)
        q = self._pointwise(x, J_old, dtau, F_old, viscosity, check)
        if q is None:
            return None, None
        R = self._residual(x, q)
        for term, data in surfaces:
            R += term.residual(x, data)
        if extra is not None:
            R += extra
        if not jacobian:
            return R, None
        data = self._jacobian_compiled(q) if self.compiled else self._jacobian_reference(q)
        for term, value in surfaces:
            term.add_jacobian(data, x, value)
        return R, self.csr(data)

    def _pointwise(self, x: np.ndarray, J_old: np.ndarray, dtau: float, F_old: np.ndarray | None,
                   viscosity: float, check: bool) -> _Pointwise | None:
        """The kinematics, the stress and the solvent flux at the quadrature
        points (None when ``check`` and the state is outside ``J > 1``)."""
        F = self.deformation(x)
        planar = F[0] * F[3] - F[1] * F[2]
        J = planar * F[4]
        if check and not (np.all(planar > 0) and np.all(F[4] > 0) and np.all(J > 1.0 + ADMISSIBLE_MARGIN)):
            return None
        cof = np.stack([F[3] * F[4], -F[2] * F[4], -F[1] * F[4], F[0] * F[4], planar])
        if self.compiled:
            m_q, grad_m = np.empty_like(J), np.empty((2, *J.shape))
            kernels.potential(x, self._km, self._kN, self._kG, m_q, grad_m)
        else:
            m_loc = x[self.m_dofs]
            m_q = np.einsum("ieq,ie->eq", self.N, m_loc)
            grad_m = np.einsum("ikeq,ie->keq", self.G, m_loc)
        # constitutive: W_vol'(J, mu)/G and W_vol''/G from hierarchy.constitutive
        dW = law.volumetric_energy_dJ(J, m_q * self.RT, self.chi, self.RT, self.omega) / self.G_mod
        d2W = law.volumetric_energy_dJ2(J, self.chi, self.RT, self.omega) / self.G_mod
        s = dW - 1.0 / J
        P = F + s * cof  # nominal stress / G, (5, ne, nq)
        if viscosity > 0.0:
            P = P + viscosity * (F - F_old) / self.l0
        # reference-frame in-plane block and C^-1
        f = F[:4] / self.l0  # [rr, rz, zr, zz]
        C00 = f[0] * f[0] + f[2] * f[2]
        C01 = f[0] * f[1] + f[2] * f[3]
        C11 = f[1] * f[1] + f[3] * f[3]
        detC = C00 * C11 - C01 * C01
        Ci00, Ci01, Ci11 = C11 / detC, -C01 / detC, C00 / detC
        # mobility (J - 1)/J0 times exp(beta phi), and d(mobility)/dJ = dmob / J0
        if self.beta == 0.0:
            mob, dmob = (J - 1.0) / self.J0, 1.0
        else:
            factor = law.mobility_factor(J, self.beta)
            mob = (J - 1.0) / self.J0 * factor
            dmob = factor * (1.0 + self.beta * (J - 1.0) / (J * J))
        flux_r = Ci00 * grad_m[0] + Ci01 * grad_m[1]  # C^-1 Grad m
        flux_z = Ci01 * grad_m[0] + Ci11 * grad_m[1]
        rate = (J - J_old) / (self.J0 * dtau) if math.isfinite(dtau) else np.zeros_like(J)
        return _Pointwise(F, cof, J, f, s, d2W, P, Ci00, Ci01, Ci11, mob, dmob, flux_r, flux_z, rate, dtau, viscosity)

    def _residual(self, x: np.ndarray, q: _Pointwise) -> np.ndarray:
        """The element part of the residual (without the facet terms)."""
        w = self.weight
        if self.compiled:
            R = np.zeros(self.n)
            mob_w = q.mob * w
            kernels.residual(q.P * w, q.rate * w, mob_w * q.flux_r, mob_w * q.flux_z, self._ku, self._km, self._kB,
                             self._kN, self._kG, R)
            return R
        R_u = np.einsum("keq,bkeq->be", q.P * w, self.B)
        R_m = np.einsum("eq,ieq->ie", q.rate * w, self.N) + np.einsum(
            "eq,ieq->ie", q.mob * q.flux_r * w, self.G[:, 0]
        ) + np.einsum("eq,ieq->ie", q.mob * q.flux_z * w, self.G[:, 1])
        R = np.bincount(self.u_dofs.ravel(), weights=R_u.ravel(), minlength=self.n)
        R += np.bincount(self.m_dofs.ravel(), weights=R_m.ravel(), minlength=self.n)
        return R

    def _jacobian_compiled(self, q: _Pointwise) -> np.ndarray:
        """The element part of the Jacobian as CSR data in the fixed pattern (fullfe.kernels)."""
        l0, J, w = self.l0, q.J, self.weight
        data = np.zeros(self._nnz)
        shape = J.shape
        gstore = np.full(shape, 1.0 / (self.J0 * q.dtau))
        gmob = np.full(shape, q.dmob / self.J0) if np.ndim(q.dmob) == 0 else q.dmob / self.J0
        kernels.jacobian(q.F, q.cof, w, l0 * (1.0 / (J * J) + q.d2W), l0 * q.s, l0 + q.viscosity, 1.0 / self.g,
                         q.mob * w, q.Ci00, q.Ci01, q.Ci11, gstore, gmob, q.flux_r, q.flux_z, l0,
                         self._kBc, self._kidx, self._kN, self._kG, self._kslot, data)
        return data

    def _jacobian_reference(self, q: _Pointwise) -> np.ndarray:
        """:meth:`_jacobian_compiled` by numpy contractions (the reference the kernels are tested against)."""
        F, cof, J, f, w, l0 = q.F, q.cof, q.J, q.f, self.weight, self.l0
        mob, flux_r, flux_z = q.mob, q.flux_r, q.flux_z
        ne = F.shape[1]
        # ---- K_uu: B^T A B with A/G = l0 [I + (1/J^2 + W'') cof x cof + s d2J/dF2]
        # (+ the viscous I), the 5x5 A formed per quadrature point and contracted
        # by batched matmul with the precomputed layouts of B (5x faster than
        # forming A B_b for all 18 shape functions elementwise and einsum)
        coef = l0 * (1.0 / (J * J) + q.d2W)
        ct = cof.transpose(1, 2, 0)  # (ne, nq, 5)
        A = (coef[..., None, None] * ct[..., :, None]) * ct[..., None, :]
        ls = l0 * q.s
        for k, l, comp, sign in HESSIAN_J:
            A[..., k, l] += sign * ls * F[comp]
        diag = np.arange(5)
        A[..., diag, diag] += l0 + q.viscosity
        AB = np.matmul(A, self._Bt).reshape(ne, -1, self.nu_loc)  # (ne, nq*5, 18)
        cB = np.einsum("keq,bkeq->beq", cof, self.B)  # cof : dF_b, (18, ne, nq)
        nu, nl = self.nu_loc, self.nu_loc + self.nm_loc
        K = np.zeros((nl, nl, ne))
        K[:nu, :nu] = np.matmul(self._BwT, AB).transpose(1, 2, 0)
        # ---- K_um: dP/dm = -(1/g) cof
        cBw = cB * w
        K[:nu, nu:] = np.einsum("aeq,jeq->aje", cBw, self.N) * (-1.0 / self.g)
        # ---- K_mm
        Gr, Gz = self.G[:, 0], self.G[:, 1]
        aR = q.Ci00 * Gr + q.Ci01 * Gz  # a_i = C^-1 Grad eta_i, (4, ne, nq)
        aZ = q.Ci01 * Gr + q.Ci11 * Gz
        K[nu:, nu:] = np.einsum("ieq,jeq->ije", (mob * w) * Gr, aR) + np.einsum("ieq,jeq->ije", (mob * w) * Gz, aZ)
        # ---- K_mu: through J (storage and mobility) and through C^-1
        dJ_b = l0 * cB  # dJ along the trial displacement, (18, ne, nq)
        gi = self.N / (self.J0 * q.dtau) + (flux_r * Gr + flux_z * Gz) * q.dmob / self.J0  # (4, ne, nq)
        K[nu:, :nu] = np.einsum("ieq,beq->ibe", gi * w, dJ_b)
        # T_i[k, l] = -((f bb)_k a_l + (f a_i)_k bb_l), bb = C^-1 Grad m
        fb_r = f[0] * flux_r + f[1] * flux_z
        fb_z = f[2] * flux_r + f[3] * flux_z
        fa_r = f[0] * aR + f[1] * aZ
        fa_z = f[2] * aR + f[3] * aZ
        T = -np.stack([
            fb_r * aR + fa_r * flux_r,  # rr
            fb_r * aZ + fa_r * flux_z,  # rz
            fb_z * aR + fa_z * flux_r,  # zr
            fb_z * aZ + fa_z * flux_z,  # zz
        ], axis=1)  # (4, 4, ne, nq)
        K[nu:, :nu] += np.einsum("ikeq,bkeq->ibe", T * (mob * w), self.B[:, :4])
        return self._matrix(K)

    def mechanical_tangent(self, x: np.ndarray) -> sp.csr_matrix:
        """Drained mechanical tangent ``d R_u / d u`` at fixed ``mu`` (symmetric)."""
        _, K = self.assemble(x, self.volume_ratio(x), 1.0)
        return K[: self.n_u, : self.n_u]


def facet_mapping(mesh: MeshQuad) -> MappingIsoparametric:
    """The mesh's isoparametric mapping with an inverse solved to 1e-9 in
    reference coordinates instead of scikit-fem's 1e-12: on the thin elements
    under a wet top (heights ~1e-5 of the coordinates: seed-cylinder with the
    0.029 s ramp) the round-off of ``x - F(X)`` divided by the element size
    exceeds 1e-12 and the exact first iterate (the elements are rectangles) is
    never accepted. 1e-9 of an element is far below every other error."""
    from skfem.mapping import MappingIsoparametric

    class _Mapping(MappingIsoparametric):
        def invF(self, x: np.ndarray, tind: np.ndarray | None = None, newton_max_iters: int = 50,
                 newton_tol: float = 1e-9) -> np.ndarray:
            return super().invF(x, tind=tind, newton_max_iters=newton_max_iters, newton_tol=newton_tol)

    return _Mapping(mesh, mesh.elem(), mesh.bndelem)


def _surface_terms(surface) -> list:
    """``surface`` of :meth:`Discretisation.assemble` as a list of ``(term, data)`` pairs."""
    if surface is None:
        return []
    if isinstance(surface, tuple) and len(surface) == 2 and isinstance(surface[0], FacetFlux):
        return [surface]
    return list(surface)


class FacetFlux:
    """A solvent flux through boundary facets, per unit *current* area
    ``j = k drive(m)`` (``m = mu/RT`` at the surface): a Robin-type term on the
    solvent rows.

    Per unit reference area the flux is ``j da/dA`` with ``da/dA = F_tt |F_ref T|``
    (the hoop stretch times the stretch of the boundary's tangent ``T`` in the
    section; the same as Nanson's ``det F_ref |F_ref^-T N|``). The solvent rows
    are rates of solvent volume in units of ``L D`` (fullfe.forms), so the
    term is ``- Bi int drive (da/dA) eta 2 pi r dS`` with ``Bi = k L / D`` and
    ``r`` the reference radius (mesh coordinate 0), and the inflow rate is
    ``Bi int drive (da/dA) 2 pi r dS``: the row sum of the residual over all
    dofs is then the change of the absorbed volume minus the inflow, so the
    discrete balance telescopes as with the Dirichlet reaction.
    Subclasses give ``drive`` and its derivative at the facet quadrature points.
    """

    def __init__(self, disc: Discretisation, facets: np.ndarray, biot: float):
        from skfem import FacetBasis

        mesh = disc.section.mesh
        self.disc = disc
        self.biot = float(biot)
        self.facets = np.asarray(facets)
        mapping = facet_mapping(mesh)
        self.ubasis = FacetBasis(mesh, ElementVector(ElementQuad2()), mapping=mapping, facets=facets,
                                 intorder=INTORDER)
        self.mbasis = FacetBasis(mesh, ElementQuad1(), mapping=mapping, facets=facets,
                                 quadrature=self.ubasis.quadrature)
        r_q = self.ubasis.global_coordinates().value[0]  # (nf, nq), > 0 on every facet off the axis
        self.weight = 2.0 * np.pi * r_q * self.ubasis.dx
        normal = self.ubasis.normals.value  # (2, nf, nq), outward
        self.tangent = np.stack([-normal[1], normal[0]])
        B = []
        for phi in self.ubasis.basis:
            f = phi[0]
            B.append(np.stack([f.grad[0, 0], f.grad[0, 1], f.grad[1, 0], f.grad[1, 1], f.value[0] / r_q]))
        self.B = np.array(B)  # dF_ref of every local displacement shape function (18, 5, nf, nq)
        self.N = np.array([phi[0].value for phi in self.mbasis.basis])  # (4, nf, nq)
        self.u_dofs = self.ubasis.element_dofs  # (18, nf)
        self.m_dofs = self.mbasis.element_dofs + disc.n_u  # (4, nf), global
        self.n_u = disc.n_u
        # where the facet's matrix entries sit in the discretisation's fixed CSR pattern
        self._mm_slots = disc.slots(np.broadcast_to(self.m_dofs[:, None, :], (4, 4, self.m_dofs.shape[1])),
                                    np.broadcast_to(self.m_dofs[None, :, :], (4, 4, self.m_dofs.shape[1])))
        self._mu_slots = disc.slots(np.broadcast_to(self.m_dofs[:, None, :], (4, 18, self.m_dofs.shape[1])),
                                    np.broadcast_to(self.u_dofs[None, :, :], (4, 18, self.m_dofs.shape[1])))

    def _kinematics(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``da/dA`` and its derivative with respect to the components of ``F_ref``."""
        grad = np.einsum("bkeq,be->keq", self.B, x[self.u_dofs])
        Fr = IDENTITY5[:, None, None] + grad
        Tr, Tz = self.tangent
        a_r = Fr[0] * Tr + Fr[1] * Tz  # F_ref T, in-plane
        a_z = Fr[2] * Tr + Fr[3] * Tz
        stretch = np.sqrt(a_r * a_r + a_z * a_z)
        ratio = Fr[4] * stretch
        d = Fr[4] / stretch
        dratio = np.stack([d * a_r * Tr, d * a_r * Tz, d * a_z * Tr, d * a_z * Tz, stretch])  # (5, nf, nq)
        return ratio, dratio

    def _m(self, x: np.ndarray) -> np.ndarray:
        """``m`` at the facet quadrature points."""
        return np.einsum("ieq,ie->eq", self.N, x[self.m_dofs])

    def drive(self, x: np.ndarray, data) -> tuple[np.ndarray, np.ndarray]:
        """``drive`` and ``d drive / dm`` at the facet quadrature points."""
        raise NotImplementedError

    def area(self, x: np.ndarray) -> float:
        """The facets' current area (non-dimensional), ``int (da/dA) 2 pi r dS``."""
        ratio, _ = self._kinematics(x)
        return float(np.sum(ratio * self.weight))

    def inflow_rate(self, x: np.ndarray, data) -> float:
        """Non-dimensional solvent volume inflow rate through the facets."""
        ratio, _ = self._kinematics(x)
        return self.biot * float(np.sum(self.drive(x, data)[0] * ratio * self.weight))

    def residual(self, x: np.ndarray, data) -> np.ndarray:
        ratio, _ = self._kinematics(x)
        q = -self.biot * self.drive(x, data)[0] * ratio * self.weight
        return np.bincount(self.m_dofs.ravel(), weights=np.einsum("eq,ieq->ie", q, self.N).ravel(),
                           minlength=self.disc.n)

    def _blocks(self, x: np.ndarray, data) -> tuple[np.ndarray, np.ndarray]:
        ratio, dratio = self._kinematics(x)
        drive, ddrive = self.drive(x, data)
        w = self.biot * self.weight
        # d/dm_j: - Bi (d drive/dm) (da/dA) N_i N_j
        K_mm = -np.einsum("ieq,jeq->ije", self.N * (ddrive * ratio * w), self.N)
        # d/du_b: - Bi drive N_i (d(da/dA)/dF_ref : dF_b)
        dA_b = np.einsum("keq,bkeq->beq", dratio, self.B)  # (18, nf, nq)
        K_mu = -np.einsum("ieq,beq->ibe", self.N * (drive * w), dA_b)
        return K_mm, K_mu

    def add_jacobian(self, data: np.ndarray, x: np.ndarray, value) -> None:
        """Add the term's Jacobian to the CSR data of the discretisation's pattern."""
        K_mm, K_mu = self._blocks(x, value)
        np.add.at(data, self._mm_slots, K_mm.ravel())
        np.add.at(data, self._mu_slots, K_mu.ravel())

    def jacobian(self, x: np.ndarray, data) -> sp.csr_matrix:
        """The term's Jacobian alone (n x n)."""
        full = np.zeros(self.disc._nnz)
        self.add_jacobian(full, x, data)
        return self.disc.csr(full)


class WetSurface(FacetFlux):
    """The flux-limited wetted surface: ``j = k_s (mu_ext - mu)/RT``
    (``drive = m_ext - m``, ``data`` = ``m_ext`` at every mu dof), ``Bi = k_s L / D``."""

    def drive(self, x: np.ndarray, m_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dofs = self.m_dofs - self.n_u
        value = np.einsum("ieq,ie->eq", self.N, m_ext[dofs] - x[self.m_dofs])
        return value, -np.ones_like(value)


class VapourSurface(FacetFlux):
    """A dry free surface in a vapour of solvent activity ``a`` (``data``):
    ``j = k_v (a - exp(mu/RT))`` (``Bi = k_v L / D``), nonlinear in the surface
    ``mu``; it vanishes at ``mu = RT ln a`` and tends to ``k_v a`` as the
    surface dries (``J -> 1``, ``mu -> -inf``)."""

    def drive(self, x: np.ndarray, activity: float) -> tuple[np.ndarray, np.ndarray]:
        e = np.exp(self._m(x))
        return activity - e, -e
