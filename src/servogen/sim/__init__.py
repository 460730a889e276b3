"""servogen.sim — plant, camera measurement, run set-up, the per-sample and fused loops,
results and figures.

``simulate(scenario, **overrides) -> Result`` runs a scenario (see
:mod:`servogen.sim.scenarios`); figures are drawn apart, by :mod:`servogen.sim.figures`.
"""

from servogen.sim.loop import run_closed_loop
from servogen.sim.result import Result
from servogen.sim.run import Run, make_run
from servogen.sim.scenarios import list_scenarios, load_scenario
from servogen.sim.simulation import reference_gamma, simulate

__all__ = ["Result", "Run", "list_scenarios", "load_scenario", "make_run", "reference_gamma",
           "run_closed_loop", "simulate"]
