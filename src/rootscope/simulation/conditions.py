"""Growth conditions as documented, multiplicative changes of CPlantBox parameters.

Each condition multiplies parameter means (and their deviations, keeping the
coefficient of variation) of two classes of roots: ``axial`` roots that start at the
seed (tap / primary, seminal, basal, shoot-borne roots) and ``lateral`` roots (all
branches). The changes are moderate (20-40 %), in the directions the literature
reports. CPlantBox parameters used:

- ``r``  initial elongation rate [cm/day]      - ``lmax`` maximal root length [cm]
- ``ln`` inter-lateral distance [cm] (larger = fewer laterals)
- ``lb`` basal zone without laterals [cm]      - ``la`` apical zone without laterals [cm]
- ``theta`` insertion angle to the parent [rad] (smaller = steeper; capped below pi/2)
- ``a`` radius [cm]
- ``tropismN`` strength of the tropism (number of trials: more = straighter response)
- ``tropismS`` random deflection per cm (larger = more tortuous)

The measured consequence (the project's brief, measured before this module was written):
with moderate perturbations (20-40 % on elongation rate, maximal length, inter-branch
distance, insertion angle, tropism, radius) over three species and random ages of
15-30 days, a gradient-boosting classifier recovers the condition from the true
whole-plant traits in 92 % of plants (the species in 99.6 %); control vs drought is the
main confusion, since faster axial growth looks like extra age.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import RootscopeError
from .engine import require_plantbox
from .species import THETA_MAX, root_classes


@dataclass(frozen=True)
class Condition:
    """A growth condition: multiplicative factors per root class and parameter."""

    key: str
    summary: str
    rationale: str
    reference: str
    axial: dict = field(default_factory=dict)
    lateral: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "key": self.key,
            "summary": self.summary,
            "rationale": self.rationale,
            "reference": self.reference,
            "axial": dict(self.axial),
            "lateral": dict(self.lateral),
        }


CONTROL = Condition(
    "control",
    "well-watered, fertilised, loose soil: the parameter file as published",
    "Reference condition; only the species' natural variation.",
    "CPlantBox parameter files (Schnepf et al. 2018, Zhou et al. 2020)",
)

DROUGHT = Condition(
    "drought",
    "deeper: faster axial elongation, steeper gravitropism, fewer and steeper laterals",
    "Under water deficit, plants invest in axial roots that reach deep, wet soil "
    "('steep, cheap and deep'): faster elongation and larger maximal length of the axial "
    "roots (+30 %, +25 %), stronger gravitropism (+40 %), steeper seminal/basal angles "
    "(-25 %), a longer lateral-free basal zone (+40 %, fewer shallow laterals), sparser "
    "branching on every root (inter-branch distance +30 %) and steeper, slightly slower "
    "laterals (angle -20 %, rate -15 %).",
    "Lynch J.P. (2013) Steep, cheap and deep: an ideotype to optimize water and N "
    "acquisition by maize root systems. Annals of Botany 112:347-357.",
    axial={"r": 1.30, "lmax": 1.25, "tropismN": 1.40, "theta": 0.75, "lb": 1.40, "ln": 1.30},
    lateral={"ln": 1.30, "theta": 0.80, "r": 0.85},
)

NITROGEN_DEFICIT = Condition(
    "nitrogen_deficit",
    "longer primary, fewer laterals",
    "Mild N deficiency stimulates axial (primary) root elongation (+20 % rate, +20 % "
    "maximal length) as a foraging response, while lateral root density drops more than "
    "the axial roots gain, so there are fewer laterals: inter-branch distance +40 % on "
    "every root and a longer unbranched apical zone (+30 %); roots are "
    "slightly thinner (-10 %).",
    "Gruber B.D., Giehl R.F.H., Friedel S., von Wiren N. (2013) Plasticity of the "
    "Arabidopsis root system under nutrient deficiencies. Plant Physiology 163:161-179.",
    axial={"r": 1.20, "lmax": 1.20, "la": 1.30, "ln": 1.40, "a": 0.90},
    lateral={"ln": 1.40, "la": 1.30, "a": 0.90},
)

PHOSPHORUS_DEFICIT = Condition(
    "phosphorus_deficit",
    "shallower: shorter primary, more and longer laterals at shallower angles",
    "Phosphate is immobile and enriched in the topsoil; P-starved plants shift to "
    "topsoil foraging: primary/axial growth slows (-30 % rate, -30 % maximal length, "
    "weaker gravitropism -30 %, flatter seminal/basal angles +30 %), laterals emerge "
    "closer to the tip (apical zone -30 %, basal zone -30 %: with the slowed meristem, "
    "branching reaches the tip) and closer to each other on every root (inter-branch "
    "distance -25 %), and they grow longer (rate +25 %, maximal length +30 %) and "
    "flatter (+15 %).",
    "Lopez-Bucio J., Cruz-Ramirez A., Herrera-Estrella L. (2003) The role of nutrient "
    "availability in regulating root architecture. Current Opinion in Plant Biology "
    "6:280-287; Lynch J.P., Brown K.M. (2001) Topsoil foraging. Plant and Soil 237:225-237.",
    axial={"r": 0.70, "lmax": 0.70, "tropismN": 0.70, "theta": 1.30, "la": 0.70, "lb": 0.70, "ln": 0.75},
    lateral={"ln": 0.75, "r": 1.25, "lmax": 1.30, "theta": 1.15},
)

COMPACTION = Condition(
    "compaction",
    "shorter, thicker, more tortuous roots that elongate slowly",
    "Mechanical impedance slows root elongation (-35 % rate, -25 % maximal length for "
    "all roots), roots thicken radially (+35 % radius) and are deflected more often "
    "(+30 % random tortuosity); laterals emerge somewhat closer to each other on every "
    "root (-15 %).",
    "Bengough A.G., McKenzie B.M., Hallett P.D., Valentine T.A. (2011) Root elongation, "
    "water stress, and mechanical impedance: a review of limiting stresses and beneficial "
    "root tip traits. Journal of Experimental Botany 62:59-68.",
    axial={"r": 0.65, "lmax": 0.75, "a": 1.35, "tropismS": 1.30, "ln": 0.85},
    lateral={"r": 0.65, "lmax": 0.75, "a": 1.35, "tropismS": 1.30, "ln": 0.85},
)

CONDITIONS: dict = {c.key: c for c in [CONTROL, DROUGHT, NITROGEN_DEFICIT, PHOSPHORUS_DEFICIT, COMPACTION]}

# deviation attribute of each mean attribute (CPlantBox RootRandomParameter)
_DEV = {"r": "rs", "lmax": "lmaxs", "ln": "lns", "lb": "lbs", "la": "las", "theta": "thetas", "a": "a_s"}


def condition_names() -> list:
    return list(CONDITIONS)


def get_condition(key: str) -> Condition:
    k = str(key).strip().lower().replace("-", "_").replace(" ", "_")
    if k in CONDITIONS:
        return CONDITIONS[k]
    raise RootscopeError(f"unknown condition {key!r}; valid conditions: {', '.join(CONDITIONS)}")


def parse_conditions(names) -> list:
    if names is None:
        return list(CONDITIONS)
    if isinstance(names, str):
        names = [names]
    out = []
    for n in names:
        for part in str(n).split(","):
            if part.strip():
                out.append(get_condition(part).key)
    if not out:
        raise RootscopeError(f"no condition given; valid conditions: {', '.join(CONDITIONS)}")
    return list(dict.fromkeys(out))


def apply_condition(plant, condition: Condition) -> dict:
    """Multiply the plant's random parameters by the condition's factors.

    Returns {subType: "axial"/"lateral"} (which class each root type was treated as).
    """
    pb = require_plantbox()
    classes = root_classes(plant)
    for rp in plant.getOrganRandomParameter(pb.root):
        st = int(rp.subType)
        if st <= 0:
            continue
        factors = condition.axial if classes.get(st) == "axial" else condition.lateral
        for name, f in factors.items():
            setattr(rp, name, getattr(rp, name) * f)
            if name in _DEV:
                setattr(rp, _DEV[name], getattr(rp, _DEV[name]) * f)
            if name == "theta":
                rp.theta = min(rp.theta, THETA_MAX)
    return classes
