"""Scanner simulator: structured-light-like virtual scans of any surface, with truth."""

from .simulate import (  # noqa: F401
    LABEL_NAMES, LABEL_OBJECT, LABEL_OUTLIER, LABEL_PLATE, LABEL_TABLE, ScannerConfig, ScanTruth,
    SimulatedScan, random_rotation, simulate_scan, write_simulated_scan,
)
