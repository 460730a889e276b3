"""servogen.sim — plant, camera measurement, sampled-data runner, results and figures.

``simulate(scenario, **overrides) -> Result`` runs a scenario (see
:mod:`servogen.sim.scenarios`); figures are drawn apart, by :mod:`servogen.sim.figures`.
"""

from servogen.sim.result import Result
from servogen.sim.runner import reference_gamma, run_closed_loop, simulate
from servogen.sim.scenarios import list_scenarios, load_scenario

__all__ = ["Result", "list_scenarios", "load_scenario", "reference_gamma", "run_closed_loop",
           "simulate"]
