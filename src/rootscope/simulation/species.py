"""The 12 species of the benchmark: CPlantBox parameter files, system type, ages.

Every species is a literature parameterisation shipped with CPlantBox (the file names
carry the source, e.g. ``Brassica_napus_a_Leitner_2010``). The age range (days after
sowing) of each was chosen by simulating all five conditions and counting *visible*
roots (rootscope's visibility rule at the 0.05 cm scanner resolution): ``lt100``
species stay (almost always) below 100 visible roots over their range, ``100to500``
species mostly between 100 and 500. Fast-branching systems (Crypsis with 50 basal
roots, sunflower, faba bean, wheat) are grown for fewer days so that plants with 500
or more roots stay rare. Measured on the ``benchmark`` preset (seed 0, 50 plants per
species, all conditions; compaction gives the small ones, P deficit the big ones):

=====================  =======  ========  ==========  =====================
species                system   ages (d)  size class  visible roots (median)
=====================  =======  ========  ==========  =====================
daucus_carota          tap      22-38     lt100       5-141 (35)
brassica_napus         tap      10-16     lt100       4-117 (29)
helianthus_annuus      tap      11-17     100to500    15-651 (152)
glycine_max            tap      6-12      lt100       25-93 (59)
lupinus_albus          tap      12-20     100to500    50-687 (132)
medicago_truncatula    tap      6-10      lt100       12-206 (56)
pisum_sativum          tap      16-24     100to500    16-707 (142)
vicia_faba             tap      11-18     100to500    31-670 (161)
zea_mays               fibrous  24-36     100to500    80-369 (229)
triticum_aestivum      fibrous  11-17     100to500    28-459 (188)
hordeum_vulgare        fibrous  10-20     lt100       15-99 (51)
crypsis_aculeata       fibrous  5-7       100to500    36-360 (134)
=====================  =======  ========  ==========  =====================

Over those 600 plants: 329 lt100, 260 100to500, 11 ge500.

Many files give zero standard deviations, so every plant's parameters get extra
within-plant variation (``VARIATION_CV`` of the mean for r, lmax, ln, theta and the
number of basal roots, where the file's own deviation is smaller) and a per-plant
multiplicative jitter of the means (``PLANT_JITTER``), so plants differ in topology.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import RootscopeError
from .engine import require_plantbox

#: within-plant coefficient of variation set where a file's deviation is smaller
VARIATION_CV = 0.15
#: standard deviation (log scale) of the per-plant jitter of r, lmax, ln, theta
PLANT_JITTER = 0.08
#: parameters that get the within-plant variation: (mean attribute, deviation attribute)
VARIED = (("r", "rs"), ("lmax", "lmaxs"), ("ln", "lns"), ("theta", "thetas"))
#: largest insertion angle allowed after perturbation [rad] (just below horizontal)
THETA_MAX = 1.55


@dataclass(frozen=True)
class Species:
    """One simulated species.

    ``system`` is "tap" (dicot with a tap root) or "fibrous" (monocot with seminal /
    basal / shoot-borne roots). ``ages`` is the default range of days after sowing;
    ``size_class`` the visible-root-count class at those ages ("lt100" or "100to500").
    ``box`` is the container (x, y, depth) in cm.
    """

    key: str
    name: str
    common_name: str
    parameter_file: str
    system: str
    group: str
    ages: tuple
    size_class: str
    box: tuple = (60.0, 60.0, 120.0)
    reference: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ages"] = list(self.ages)
        d["box"] = list(self.box)
        return d


SPECIES: dict = {
    s.key: s
    for s in [
        Species(
            "daucus_carota",
            "Daucus carota",
            "carrot",
            "Daucus_carota.xml",
            "tap",
            "dicot",
            (22, 38),
            "lt100",
            reference="CPlantBox parameter file Daucus_carota",
        ),
        Species(
            "brassica_napus",
            "Brassica napus",
            "oilseed rape",
            "Brassica_napus_a_Leitner_2010.xml",
            "tap",
            "dicot",
            (10, 16),
            "lt100",
            reference="Leitner et al. 2010",
        ),
        Species(
            "helianthus_annuus",
            "Helianthus annuus",
            "sunflower",
            "Heliantus_Pages_2013.xml",
            "tap",
            "dicot",
            (11, 17),
            "100to500",
            reference="Pages 2013",
        ),
        Species(
            "glycine_max",
            "Glycine max",
            "soybean",
            "Glycine_max.xml",
            "tap",
            "dicot",
            (6, 12),
            "lt100",
            reference="CPlantBox parameter file Glycine_max",
        ),
        Species(
            "lupinus_albus",
            "Lupinus albus",
            "white lupin",
            "Lupinus_albus_Leitner_2014.xml",
            "tap",
            "dicot",
            (12, 20),
            "100to500",
            reference="Leitner et al. 2014",
        ),
        Species(
            "medicago_truncatula",
            "Medicago truncatula",
            "barrel medic",
            "Medicago_truncatula_Postma_2011.xml",
            "tap",
            "dicot",
            (6, 10),
            "lt100",
            reference="Postma and Lynch 2011",
        ),
        Species(
            "pisum_sativum",
            "Pisum sativum",
            "pea",
            "Pisum_sativum_a_Pagès_2014.xml",
            "tap",
            "dicot",
            (16, 24),
            "100to500",
            reference="Pages et al. 2014",
        ),
        Species(
            "vicia_faba",
            "Vicia faba",
            "faba bean",
            "Faba_synMRI.xml",
            "tap",
            "dicot",
            (11, 18),
            "100to500",
            reference="CPlantBox Faba_synMRI (MRI-derived)",
        ),
        Species(
            "zea_mays",
            "Zea mays",
            "maize",
            "Zea_mays_4_Leitner_2014.xml",
            "fibrous",
            "monocot",
            (24, 36),
            "100to500",
            reference="Leitner et al. 2014",
        ),
        Species(
            "triticum_aestivum",
            "Triticum aestivum",
            "wheat",
            "wheat.xml",
            "fibrous",
            "monocot",
            (11, 17),
            "100to500",
            reference="CPlantBox parameter file wheat",
        ),
        Species(
            "hordeum_vulgare",
            "Hordeum vulgare",
            "spring barley",
            "spring_barley_CF12.xml",
            "fibrous",
            "monocot",
            (10, 20),
            "lt100",
            reference="CPlantBox spring_barley_CF12",
        ),
        Species(
            "crypsis_aculeata",
            "Crypsis aculeata",
            "prickle grass",
            "Crypsis_aculeata_Clausnitzer_1994.xml",
            "fibrous",
            "monocot",
            (5, 7),
            "100to500",
            reference="Clausnitzer and Hopmans 1994",
        ),
    ]
}


def species_names() -> list:
    return list(SPECIES)


def get_species(key: str) -> Species:
    """Return the Species for ``key`` (case-insensitive, '-' or ' ' for '_')."""
    k = str(key).strip().lower().replace("-", "_").replace(" ", "_")
    if k in SPECIES:
        return SPECIES[k]
    raise RootscopeError(f"unknown species {key!r}; valid species: {', '.join(SPECIES)}")


def parse_species(names) -> list:
    """Turn a list (or comma-separated string) of species names into Species keys."""
    if names is None:
        return list(SPECIES)
    if isinstance(names, str):
        names = [n for n in names.split(",")]
    out = []
    for n in names:
        for part in str(n).split(","):
            if part.strip():
                out.append(get_species(part).key)
    if not out:
        raise RootscopeError(f"no species given; valid species: {', '.join(SPECIES)}")
    return list(dict.fromkeys(out))


# --------------------------------------------------------------------------- parameter classes


def root_classes(plant) -> dict:
    """Map root subType -> "axial" (starts at the seed) or "lateral".

    Axial roots are the tap/primary root (subType 1), basal roots (subType 4, when the
    seed makes any) and shoot-borne roots (subType 5, when active), unless a file also
    lists that subType as someone's lateral. Everything else is a lateral.
    """
    pb = require_plantbox()
    rps = [rp for rp in plant.getOrganRandomParameter(pb.root) if rp.subType > 0]
    seed = plant.getOrganRandomParameter(pb.seed)[0]
    successors: set[int] = set()
    for rp in rps:
        for group in rp.successorST:
            successors.update(int(s) for s in group)
    axial = {1}
    if seed.maxB > 0 and seed.firstB < 1e5:
        axial.add(4)
    if seed.nC > 0 and seed.firstSB < 1e5:
        axial.add(5)
    axial -= successors - {1}
    return {int(rp.subType): ("axial" if int(rp.subType) in axial else "lateral") for rp in rps}


def add_variation(plant, rng: np.random.Generator, cv: float = VARIATION_CV, jitter: float = PLANT_JITTER) -> dict:
    """Give the plant's random parameters variation; return the per-plant factors used.

    Within-plant: deviation = max(file's deviation, cv x mean) for r, lmax, ln, theta
    and the seed's number of basal roots. Between plants: one log-normal factor per
    parameter (sd ``jitter``) multiplies that parameter's mean for all root types.
    """
    pb = require_plantbox()
    factors = {p: float(np.exp(rng.normal(0.0, jitter))) for p, _ in VARIED}
    for rp in plant.getOrganRandomParameter(pb.root):
        if rp.subType <= 0:
            continue
        for mean, dev in VARIED:
            m = getattr(rp, mean) * factors[mean]
            if mean == "theta":
                m = min(m, THETA_MAX)
            setattr(rp, mean, m)
            setattr(rp, dev, max(getattr(rp, dev), cv * abs(m)))
    seed = plant.getOrganRandomParameter(pb.seed)[0]
    if seed.maxB > 0:
        seed.maxBs = max(seed.maxBs, cv * seed.maxB)
    return {k: round(v, 6) for k, v in factors.items()}
