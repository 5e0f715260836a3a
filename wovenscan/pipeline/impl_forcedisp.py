"""Stage implementation: force–displacement analysis of the scene's test-machine CSV."""

from __future__ import annotations

from ..forcedisp.analysis import UNITS, analyse_force_displacement, read_force_displacement_csv
from .graph import StageOutput


def force_displacement(inputs: dict, params: dict, ctx) -> StageOutput:
    """Read ``inputs["csv"]`` with the manifest's columns/units and analyse it."""
    import warnings

    data = read_force_displacement_csv(
        inputs["csv"], params["displacement_column"], params["force_column"],
        displacement_unit=params.get("displacement_unit", "mm"),
        force_unit=params.get("force_unit", "N"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # collected in result.warnings instead
        r = analyse_force_displacement(data.displacement, data.force,
                                       linear_range=params.get("linear_range", 10.0))
    m = r.to_dict()
    m["summary"] = [
        {"label": "K_0 (test, Δ ≤ %g mm)" % r.linear_range, "value": r.k0, "unit": UNITS["k0"]},
        {"label": "K_0 fit R²", "value": r.r2, "unit": ""},
        {"label": "peak force", "value": r.peak_force, "unit": "N"},
        {"label": "energy dissipated (cycle 1)", "value": r.energy_dissipated, "unit": "N*mm"},
        {"label": "permanent set (cycle 1)", "value": r.permanent_set, "unit": "mm"},
        {"label": "load cycles", "value": r.n_cycles, "unit": ""},
    ]
    if r.comparison:
        m["summary"].append({"label": "max change vs cycle 1",
                             "value": r.comparison["max_relative_change"], "unit": "1"})
    plot = {"kind": "force_displacement", "result": r, "title": "Force–displacement (Fig. 2c style)"}
    sim = inputs.get("simulated")
    if sim is not None:  # the scene's [test]: the simulated path over the measured record
        plot["simulated"] = (sim.value["displacement"], sim.value["force"])
        plot["caption"] = "measured record by cycle; grey: the simulated load-unload path of the [test] set-up"
    return StageOutput(value=r, metrics=m, warnings=list(r.warnings), artifacts={"plots": [plot]})
