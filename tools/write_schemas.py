"""Write the JSON Schemas of servogen's input files into ``docs/schemas/``.

A developer tool of the source repository (not in the wheel): ``python tools/write_schemas.py``
after changing a robot, scenario or sweep model; the tests compare the committed files with
what the package makes.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs" / "schemas"


def main() -> int:
    from servogen.robots.schema import write_json_schema as write_robot
    from servogen.sim.scenarios import write_scenario_schema
    from servogen.sweep.spec import write_json_schema as write_sweep

    DOCS.mkdir(parents=True, exist_ok=True)
    write_robot(DOCS / "robot.schema.json")
    write_scenario_schema(DOCS / "scenario.schema.json")
    write_sweep(DOCS / "sweep.schema.json")
    for name in ("robot", "scenario", "sweep"):
        print(DOCS / f"{name}.schema.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
