"""The paper's quantitative statements as a table of claims (section 6 of the
validation report).

Each :class:`Claim` is data: the statement, the paper's words, where the
product's number comes from (an extractor over the report's runs), the
paper's value and the tolerance that counts as agreement (an
:class:`Agreement`), and why that tolerance. :func:`statements` evaluates
every claim for the report's materials (and contact models) and writes one
row each: the numbers in ``product``, the verdict per material/contact in
``verdict``, the rule in ``agreement``. Nothing in a row is typed: change a
record and the row follows (``tests/test_report.py``).

The claims are the paper's (Phadnis et al. 2018): the free-swelling test,
the first droplets' absorption time, the ATR-FTIR diffusivity, the case iii
and case v measurements (the crumpling of the film by its first droplets
among them), the shapes of cases ii-vi, their saturation and relaxation
(docs/validation.md, section 6).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

from hierarchy.case import read_case
from hierarchy.crease import CREASE_RATIO
from hierarchy.classify import classify
from hierarchy.equilibrium import equilibrium_stretch, equilibrium_swelling

from .records import MATERIALS, Runs, first_emptying, is_ok, series, summary_value, value_at

CASES = ("case-ii", "case-iii", "case-iv", "case-v", "case-vi")
# each experiment's claims read from the paper's FE model and from the experiment as done
EXPERIMENT_PRESETS = {"iii": (("seed-cylinder", "the paper's FE model"), ("phadnis-cylinder", "the experiment as done")),
                      "v": (("seed-disc", "the paper's FE model"), ("phadnis-film", "the experiment as done"))}
PAPER_SHAPES = {"case-ii": "mushroom", "case-iii": "mushroom", "case-iv": "mesa", "case-v": "mesa", "case-vi": "cap"}
# growth of the max displacement over the last quarter of the train, relative
# to its train-end value, below which it counts as saturating (a sqrt(t) growth
# gives 1 - sqrt(0.75) = 0.134)
SATURATION_GROWTH = 0.05
# u_max at the end of the run over u_max at the train's end below which a feature relaxed
RELAXED_RATIO = 0.98


@dataclass(frozen=True)
class Agreement:
    """When a value agrees with the paper.

    ``kind``: ``"absolute"`` (``|x - target| <= tolerance``), ``"relative"``
    (``|x - target| <= tolerance |target|``), ``"interval"`` (``target[0] <= x
    <= target[1]``; an interval value ``(lo, hi)`` must lie inside), ``"below"``
    (``x < target``), ``"not below"`` (``x >= target``), ``"equal"`` (categories).
    """

    kind: str
    target: object
    tolerance: float = 0.0

    def holds(self, value) -> bool:
        if self.kind == "equal":
            return value == self.target
        if self.kind == "interval":
            lo, hi = self.target
            values = value if isinstance(value, tuple) else (value,)
            return all(lo <= v <= hi for v in values)
        # (1 + 1e-9): a value on the edge of the band, such as 1.6 for 1.5 ± 0.1, agrees despite round-off
        if self.kind == "absolute":
            return abs(value - self.target) <= self.tolerance * (1 + 1e-9)
        if self.kind == "relative":
            return abs(value - self.target) <= self.tolerance * abs(self.target) * (1 + 1e-9)
        if self.kind == "below":
            return value < self.target
        if self.kind == "not below":
            return value >= self.target
        raise ValueError(f"unknown agreement kind {self.kind!r}")

    def text(self, unit: str = "", scale: float = 1.0) -> str:
        """The rule in words, in the claim's display unit."""
        if self.kind == "equal":
            return f"= {self.target}"
        if self.kind == "interval":
            lo, hi = self.target
            return f"in [{lo * scale:g}, {hi * scale:g}]{unit}"
        if self.kind == "absolute":
            return f"{self.target * scale:g} ± {self.tolerance * scale:g}{unit}"
        if self.kind == "relative":
            return f"{self.target * scale:g}{unit} ± {self.tolerance:.0%}"
        return f"{'<' if self.kind == 'below' else '>='} {self.target * scale:g}{unit}"


def _missing(value) -> bool:
    if isinstance(value, tuple):
        return any(_missing(v) for v in value)
    return isinstance(value, float) and math.isnan(value)


@dataclass(frozen=True)
class Claim:
    """One quantitative statement of the paper and how the product checks it.

    ``extract(runs, material, contact)`` returns the product's value (``contact``
    is None for a claim ``per = "material"``, which does not depend on the
    contact model); NaN when the run is missing or failed.
    """

    statement: str
    paper: str
    extract: Callable
    agreement: Agreement
    reason: str
    per: str = "combo"  # "combo": every material x contact; "material": every material
    unit: str = ""
    scale: float = 1.0
    digits: int = 3

    def format(self, value) -> str:
        if isinstance(value, str):
            return value
        if isinstance(value, tuple):
            return "–".join(f"{v * self.scale:.{self.digits}g}" for v in value) + self.unit
        if value == math.inf:
            return "never"
        return f"{value * self.scale:.{self.digits}g}{self.unit}"

    def _verdict(self, value) -> str:
        if _missing(value):
            return "no result"
        if isinstance(value, str) and self.agreement.kind != "equal":
            return "not applicable"  # the extractor says why in the product column
        return "agrees" if self.agreement.holds(value) else "disagrees"

    def evaluate(self, runs: Runs, materials, contacts) -> dict:
        keys = ([(m, None) for m in materials] if self.per == "material"
                else [(m, c) for m in materials for c in contacts])
        values = {key: self.extract(runs, *key) for key in keys}
        label = {key: key[0] if key[1] is None else f"{key[0]}/{key[1]}" for key in keys}
        verdicts = {key: self._verdict(v) for key, v in values.items()}
        return {
            "statement": self.statement, "paper": self.paper,
            "agreement": self.agreement.text(self.unit, self.scale),
            "product": "; ".join(f"{label[k]}: {self.format(v)}" for k, v in values.items()),
            "verdict": "; ".join(f"{label[k]}: {verdicts[k]}" for k in keys),
            "reason": self.reason,
        }


# ---------------------------------------------------------------------------
# extractors: a number read off the report's runs (or the material itself)
# ---------------------------------------------------------------------------
@lru_cache(maxsize=None)
def _material_case(material):
    """seed-disc with a report material: the case the material-level claims read."""
    return read_case("seed-disc", [f"material.preset={MATERIALS[material]}"])


def _material(material):
    return _material_case(material).material


def free_swelling(runs, material, contact=None):
    return equilibrium_swelling(_material(material), "free")


def free_stretch(runs, material, contact=None):
    m = _material(material)
    return equilibrium_stretch(m, equilibrium_swelling(m, "free"))


def first_absorption_level0(runs, material, contact=None):
    return classify(_material_case(material))["timescales"]["absorption_s"]


def first_absorption_level1(runs, material, contact=None):
    return first_emptying(runs.get("first-droplet", material, "puddle-fv1d"))


def implied_diffusivity(runs, material, contact=None, times=(15.0, 12.0)):
    """D = (v / (S t_a))^2 for the measured 12-15 s: the absorption time measures S^2 D."""
    case = _material_case(material)
    if not case.material.drained_surface:
        # t_a = (v / (S sqrt D))^2 holds for a drained surface only: a flux-limited one
        # slows the first droplet by a factor that depends on D itself
        return "n/a (flux-limited surface)"
    sorptivity = classify(case)["timescales"]["sorptivity"]
    v = case.train.droplet_volume / case.train.footprint_area
    return tuple(v ** 2 / (sorptivity ** 2 * t) for t in times)


@lru_cache(maxsize=None)
def _preset(case_name):
    """A case preset, parsed when a claim is first evaluated (not when this module is imported)."""
    return read_case(case_name)


def stretch(case_name, displacement_key):
    """(thickness + u)/thickness of a case's run, ``u`` a summary key."""
    def extract(runs, material, contact):
        thickness = _preset(case_name).sample.thickness
        return 1.0 + summary_value(runs.get(case_name, material, contact), displacement_key) / thickness
    return extract


def summary_of(case_name, key):
    def extract(runs, material, contact):
        return summary_value(runs.get(case_name, material, contact), key)
    return extract


def imbibed_fraction(case_name):
    def extract(runs, material, contact):
        dispensed = _preset(case_name).train.dispensed_volume
        return summary_value(runs.get(case_name, material, contact), "absorbed_volume_m3") / dispensed
    return extract


def shape_of(case_name):
    def extract(runs, material, contact):
        return summary_value(runs.get(case_name, material, contact), "shape", "failed")
    return extract


def _train_series(case_name, quantity):
    """An extractor of ``quantity(record, series, train_end)`` for a case's run (NaN without a run)."""
    def extract(runs, material, contact):
        record = runs.get(case_name, material, contact)
        end = _preset(case_name).train.end_time
        return quantity(record, series(record), end) if is_ok(record) else float("nan")
    return extract


def _late_growth(record, s, end):
    u_end = value_at(s["time_s"], s["max_displacement_m"], end)
    u_before = value_at(s["time_s"], s["max_displacement_m"], 0.75 * end)
    return (u_end - u_before) / u_end if u_end > 0 else float("nan")


def _relaxation(record, s, end):
    return summary_value(record, "max_displacement_m") / value_at(s["time_s"], s["max_displacement_m"], end)


def _crease_time(case_name, key):
    """An extractor of a crease time of a case's run (s): ``key`` of its summary, inf where it is null
    (never, or still creased at the end), NaN without a run or without the criterion evaluated."""
    def extract(runs, material, contact):
        record = runs.get(case_name, material, contact)
        if not is_ok(record) or not summary_value(record, "crease_max_margin") == summary_value(record, "crease_max_margin"):
            return float("nan")
        value = summary_value(record, key)
        return value if value == value else math.inf
    return extract


def crease_onset(case_name):
    """The crease criterion's onset on a case's wetted surface (s; inf: the skin never creases)."""
    return _crease_time(case_name, "crease_onset_s")


def crease_first_end(case_name):
    """When the first creased interval closes (s; inf: still creased at the end, or never creased)."""
    return _crease_time(case_name, "crease_first_end_s")


def late_growth(case_name):
    """Growth of u_max over the last quarter of the train, relative to its train-end value."""
    return _train_series(case_name, _late_growth)


def relaxation(case_name):
    """u_max at the end of the run over u_max at the train's end."""
    return _train_series(case_name, _relaxation)


# ---------------------------------------------------------------------------
# the claims
# ---------------------------------------------------------------------------
SHAPE_REASON = (
    "shape rule of hierarchy/shape.py applied to the profile at the end of the train; level 3 gives no cap in "
    "the case-vi preset while the top is wet (a slightly domed mesa, flat part 0.60 of the half-height radius; "
    "a cap after relaxation): caps form where the footprint is below ~1.7 sqrt(D t) "
    "(hierarchy.shape.cap_region; gallery and profiles in docs/parts/shapes.md)")
SATURATING = {"case-ii": False, "case-iii": False, "case-iv": True, "case-v": True, "case-vi": True}
_CASE_V_PERIOD_S = 15.0  # the case v train's period (seed-disc, phadnis-film)

CLAIMS: tuple[Claim, ...] = (
    Claim("free-swelling J_eq", "J_eq = 2.71", free_swelling, Agreement("absolute", 2.71, 0.05),
          "chi = 0.4 with G = 75 kPa cannot give 2.71; the calibrated chi does (by construction); "
          "± 0.05 is the last digit quoted", per="material"),
    Claim("free-swelling lambda_eq", "lambda_eq = 1.39", free_stretch, Agreement("absolute", 1.39, 0.01),
          "lambda = J^(1/3); ± 0.01 is the last digit quoted", per="material"),
    Claim("first droplets absorbed in (level 0)", "12–15 s", first_absorption_level0,
          Agreement("interval", (12.0, 15.0)),
          "t_a = (v/(S sqrt D))^2 scales as 1/S^2: the two parameter sets bracket the measurement",
          per="material", unit=" s"),
    Claim("first droplets absorbed in (level 1, puddle)", "12–15 s", first_absorption_level1,
          Agreement("interval", (12.0, 15.0)),
          "the first puddle's emptying on a fresh phadnis-film sample, level 1 at resolution 4",
          per="material", unit=" s"),
    Claim("diffusion coefficient within the ATR interval", "D = 6.1e-9 in [2.6e-9, 7.0e-9] m²/s",
          implied_diffusivity, Agreement("interval", (2.6e-9, 7.0e-9)),
          "D implied by t_a = 12–15 s through the sorptivity: the absorption time of the first droplet "
          "measures S^2 D; S depends on chi", per="material", unit=" m²/s"),
    *(Claim(f"case iii centre stretch after 10 min ({preset})", "about 1.1",
            stretch(preset, "center_displacement_m"), Agreement("absolute", 1.1, 0.05),
            f"(delta + u_centre)/delta of the cylinder, {kind}; 'about' read as ± 0.05 (another reading, the top's "
            "radial stretch, in parts/what-explains.md)") for preset, kind in EXPERIMENT_PRESETS["iii"]),
    *(Claim(f"case iii max displacement ({preset})", "about 1 mm", summary_of(preset, "max_displacement_m"),
            Agreement("relative", 1e-3, 0.2), f"{kind}; 'about' read as ± 20%", unit=" mm", scale=1e3)
      for preset, kind in EXPERIMENT_PRESETS["iii"]),
    Claim("case iv max displacement", "0.18 mm", summary_of("case-iv", "train_end_max_displacement_m"),
          Agreement("relative", 0.18e-3, 0.2),
          "± 20%; a 0.1 mm film swollen to the constrained J_eq rises (J_eq - J0) x 0.1 mm / J0",
          unit=" mm", scale=1e3),
    *(Claim(f"case v max stretch ({preset})", "1.5 ± 0.1", stretch(preset, "max_displacement_m"),
            Agreement("absolute", 1.5, 0.1), f"(delta + u_max)/delta at 7 min, {kind}; the paper's ± 0.1")
      for preset, kind in EXPERIMENT_PRESETS["v"]),
    *(Claim(f"case v imbibed fraction of 280 uL in 7 min ({preset})", "97%", imbibed_fraction(preset),
            Agreement("absolute", 0.97, 0.05),
            f"{kind}; the paper's FE used a time-averaged contact area tuned to imbibe 97%; the puddle model is "
            "supply-limited; ± 5 points", unit=" %", scale=100) for preset, kind in EXPERIMENT_PRESETS["v"]),
    *(Claim(f"case v: the first droplets crease the surface ({preset})",
            "the absorption of initial few droplets leads to temporary mechanical instabilities of the surface and "
            "its crumpling", crease_onset(preset), Agreement("below", 3 * _CASE_V_PERIOD_S),
            f"{kind}; onset of the crease criterion (hierarchy.crease: lambda_n / min(lambda_r, lambda_hoop) >= "
            f"{CREASE_RATIO:g}, "
            "Hong, Zhao & Suo 2009) on the wetted top; 'initial few' read as the first three droplets (45 s); a "
            "wetted skin that creases does so within the wetting ramp", unit=" s") for preset, kind in EXPERIMENT_PRESETS["v"]),
    *(Claim(f"case v: the first crease is temporary ({preset})", "temporary mechanical instabilities",
            crease_first_end(preset), Agreement("below", 7 * 60.0),
            f"{kind}; the first creased interval closes (the ratio falls back below {CREASE_RATIO:g}) within the 7 min run; "
            "with constant contact the footprint stays wet for the whole train", unit=" s")
      for preset, kind in EXPERIMENT_PRESETS["v"]),
    *(Claim(f"shapes: case {name[5:]}", PAPER_SHAPES[name], shape_of(name), Agreement("equal", PAPER_SHAPES[name]),
            SHAPE_REASON) for name in CASES),
    *(Claim(f"case {name[5:]} max displacement {'saturates' if SATURATING[name] else 'keeps growing'} during the train",
            "saturating: iv, v, vi; growing: ii, iii", late_growth(name),
            Agreement("below" if SATURATING[name] else "not below", SATURATION_GROWTH),
            f"growth of u_max over the last quarter of the train; saturating = below {SATURATION_GROWTH:.0%} "
            "(a sqrt(t) growth gives 13%)", unit=" %", scale=100, digits=2) for name in CASES),
    *(Claim(f"case {name[5:]} features dissipate after the train", "localized features relax (Fig. 5b)",
            relaxation(name), Agreement("below", RELAXED_RATIO),
            "u_max(end of run)/u_max(train end); a drop by more than 2% counts as relaxation. With the puddle "
            "the solvent left after the train keeps swelling the sample; a wide sample needs hours "
            "(R_s^2/D_eff) to equilibrate laterally") for name in CASES),
)


def instability_row(runs: Runs) -> dict:
    """Not a claim: the runs whose solver detected an instability (their later outputs are marked)."""
    unstable = sorted(f"{base}/{m}/{c} from {summary_value(record, 'post_instability_from_s'):.3g} s"
                      for (base, m, c, _), record in runs.records.items()
                      if record is not None and summary_value(record, "post_instability", 0.0))
    return {"statement": "post-instability outputs (marked)", "paper": "-", "agreement": "-",
            "product": "; ".join(unstable) if unstable else "none",
            "verdict": "marked: not mesh-converged" if unstable else "none",
            "reason": "a run whose wetted skin reached the crease criterion (summary.json crease_onset_s) or whose "
                      "solver detected an instability (summary.json instability) reports the numbers after it as "
                      "post-instability: the models follow the smooth state, so they are not a prediction"}


def statements(runs: Runs, materials, contacts, claims=CLAIMS) -> list[dict]:
    """One row per claim (statement, paper, agreement, product, verdict, reason), then the instability note."""
    return [claim.evaluate(runs, materials, contacts) for claim in claims] + [instability_row(runs)]
