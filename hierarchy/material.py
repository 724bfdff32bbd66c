"""Material description: polymer network + solvent, in SI, validated.

A :class:`Material` holds numbers only; the physics is in
:mod:`hierarchy.constitutive`, and the methods below merely bind the material's
numbers to those functions so callers need not pass six scalars around.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from . import constitutive as law
from .errors import InputError

# Documented admissible range of the Flory parameter. Outside it the
# Flory–Huggins form is used far from where it was fitted; chi > 1.5 is a
# non-solvent. Spinodal (D_eff <= 0) states are checked by the models.
CHI_RANGE = (-1.0, 1.5)
# J0 must exceed 1 (the dry state is a log singularity) and stay "nearly dry".
REFERENCE_SWELLING_RANGE = (1.0, 1.5)
# Mobility laws: "hong" (constant D, the published model) or "exponential"
# (Hong mobility times exp(beta * phi)); docs/theory.md, "Mobility laws".
MOBILITY_LAWS = ("hong", "exponential")



# The order of ``Material.constants()`` (the compiled kernels' material array),
# written once: kernels and wrappers read ``c[C_CHI]``, ``c[C_D]``, ...
CONSTANT_NAMES = ("chi", "shear_modulus", "RT", "molar_volume", "reference_stretch", "diffusivity")
CONSTANT_INDEX = {name: k for k, name in enumerate(CONSTANT_NAMES)}
C_CHI, C_G, C_RT, C_OMEGA, C_L0, C_D = range(len(CONSTANT_NAMES))


@dataclass(frozen=True)
class Material:
    """Elastomer + solvent. All fields SI."""

    shear_modulus: float  # G of the dry network, Pa
    chi: float  # Flory–Huggins interaction parameter
    diffusivity: float  # D of solvent in the dry polymer, m^2/s
    molar_volume: float  # Omega, m^3/mol
    molar_mass: float  # solvent, kg/mol (turns masses into volumes)
    temperature: float  # K
    reference_swelling: float  # J0 of the stress-free pre-swollen state
    surface_tension: float = 0.0179  # solvent, N/m (spreading-time estimate only)
    mobility_law: str = "hong"  # "hong" | "exponential"
    mobility_exponent: float = 0.0  # beta of the exponential law (dimensionless, >= 0; 0 under the Hong law)
    surface_permeance: float = math.inf  # k_s of the wetted surface, m/s (inf = drained, mu = 0)
    name: str = "custom"
    description: str = field(default="", compare=False)

    def __post_init__(self):
        checks = {
            "material.shear_modulus": self.shear_modulus,
            "material.diffusivity": self.diffusivity,
            "material.molar_volume": self.molar_volume,
            "material.molar_mass": self.molar_mass,
            "material.temperature": self.temperature,
            "material.surface_tension": self.surface_tension,
        }
        for name, value in checks.items():
            if not (np.isfinite(value) and value > 0):
                raise InputError(name, value, "a positive value")
        lo, hi = CHI_RANGE
        if not (np.isfinite(self.chi) and lo <= self.chi <= hi):
            raise InputError("material.chi", self.chi, f"a number in [{lo}, {hi}]")
        lo, hi = REFERENCE_SWELLING_RANGE
        if not (np.isfinite(self.reference_swelling) and lo < self.reference_swelling <= hi):
            raise InputError(
                "material.reference_swelling", self.reference_swelling,
                f"J0 with {lo} < J0 <= {hi} (the dry state J = 1 is singular)",
            )
        if self.mobility_law not in MOBILITY_LAWS:
            raise InputError("material.mobility_law", self.mobility_law, "one of: " + ", ".join(MOBILITY_LAWS))
        if not (np.isfinite(self.mobility_exponent) and self.mobility_exponent >= 0):
            raise InputError("material.mobility_exponent", self.mobility_exponent, "a finite number >= 0")
        if self.mobility_law == "hong" and self.mobility_exponent != 0:
            raise InputError(
                "material.mobility_exponent", self.mobility_exponent,
                "0 with mobility_law = \"hong\" (set mobility_law = \"exponential\" to use beta)",
            )
        if not (self.surface_permeance > 0 and not np.isnan(self.surface_permeance)):
            raise InputError("material.surface_permeance", self.surface_permeance, "a positive value in m/s, or inf (drained)")

    # ---- derived constants -------------------------------------------------
    @property
    def drained_surface(self) -> bool:
        """True when the wetted surface is held at ``mu = mu_ext`` (``k_s = inf``)."""
        return math.isinf(self.surface_permeance)

    @property
    def RT(self) -> float:
        return law.GAS_CONSTANT * self.temperature

    @property
    def reference_stretch(self) -> float:
        """``l0 = J0^(1/3)``."""
        return law.reference_stretch(self.reference_swelling)

    @property
    def solvent_density(self) -> float:
        """kg/m^3, from molar mass and molar volume."""
        return self.molar_mass / self.molar_volume

    @property
    def reference_chemical_potential(self) -> float:
        """``mu0`` (J/mol) of the stress-free reference state."""
        return law.reference_chemical_potential(
            self.reference_swelling, self.chi, self.shear_modulus, self.RT, self.molar_volume
        )

    @property
    def reference_concentration(self) -> float:
        """``c0`` (mol per m^3 of dry polymer)."""
        return law.reference_concentration(self.reference_swelling, self.molar_volume)

    @property
    def elastic_number(self) -> float:
        """``Omega G / RT``: network stiffness against mixing."""
        return self.molar_volume * self.shear_modulus / self.RT

    def constants(self) -> np.ndarray:
        """``[chi, G, RT, Omega, l0, D]`` as a float64 array, the argument order
        of the constrained-layer functions (what compiled kernels receive); read
        an entry by its name in :data:`CONSTANT_INDEX` (``c[C_D]``), never by a
        bare number."""
        return np.array([getattr(self, name) for name in CONSTANT_NAMES], dtype=np.float64)

    # ---- bound constitutive functions ---------------------------------------
    def free_chemical_potential(self, J):
        return law.free_chemical_potential(J, self.chi, self.shear_modulus, self.RT, self.molar_volume)

    def lateral_chemical_potential(self, J):
        return law.lateral_chemical_potential(
            J, self.chi, self.shear_modulus, self.RT, self.molar_volume, self.reference_stretch
        )

    def lateral_effective_diffusivity(self, J):
        """Dry-frame ``D_eff(J)`` of the laterally constrained layer (m^2/s)."""
        return law.lateral_effective_diffusivity(J, *self.constants())

    def lateral_kirchhoff_potential(self, J):
        return law.lateral_kirchhoff_potential(J, *self.constants())

    def mobility_factor(self, J):
        """``exp(beta phi)``: the factor on the Hong mobility (1 for the Hong law)."""
        return law.mobility_factor(J, self.mobility_exponent)

    def with_changes(self, **changes) -> "Material":
        values = asdict(self)
        values.update(changes)
        return Material(**values)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["solvent_density"] = self.solvent_density
        d["reference_chemical_potential"] = self.reference_chemical_potential
        return d
