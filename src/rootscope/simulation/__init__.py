"""Simulated benchmark data: CPlantBox root systems, a virtual scanner, exact ground truth.

CPlantBox (GPL-3) is optional and imported lazily, only inside this subpackage, when a
plant is grown; everything else (species and condition tables, the scanner, the
manifest tools) works without it. Install it with ``pip install rootscope[sim]``.

Main entry points:

- ``generate_dataset(out_dir, preset, ...)``: the `rootscope simulate` command
- ``simulate_tree(species, condition, age, seed)``: one plant as a RootTree (cm)
- ``scan(tree, "realistic" | "clean" | ScannerSettings, rng)``: the virtual scanner
- ``dataset_table(out_dir)``: markdown description of a data set

The data-set format itself (manifest, split, truth files) is ``rootscope.dataset``.
"""

from .conditions import (
    CONDITIONS,
    Condition,
    apply_condition,
    condition_names,
    get_condition,
)
from .dataset import (
    PRESETS,
    DatasetResult,
    PlantSpec,
    Preset,
    dataset_table,
    generate_dataset,
    generate_plant,
    get_preset,
    plan_dataset,
    plant_seed,
    simulate_tree,
)
from .scanner import (
    SCANNERS,
    ScannerSettings,
    get_scanner,
    scan,
    scanner_settings,
    visible_mask,
)
from .species import SPECIES, Species, get_species, species_names

__all__ = [
    "CONDITIONS",
    "PRESETS",
    "SCANNERS",
    "SPECIES",
    "Condition",
    "DatasetResult",
    "PlantSpec",
    "Preset",
    "ScannerSettings",
    "Species",
    "apply_condition",
    "condition_names",
    "dataset_table",
    "generate_dataset",
    "generate_plant",
    "get_condition",
    "get_preset",
    "get_scanner",
    "get_species",
    "plan_dataset",
    "plant_seed",
    "scan",
    "scanner_settings",
    "simulate_tree",
    "species_names",
    "visible_mask",
]
