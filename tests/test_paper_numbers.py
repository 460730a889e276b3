"""The paper's scenarios give the numbers they gave when this file was written, to 1e-9 px
(the issue of laws as plugins: making the law a plugin must not move them).

The numbers are the largest image errors after settling (15-40 s) of the fused compiled
loop, and the final first component of theta_hat; docs/scenarios.md's table rounds them.
They were produced on x86-64 with gcc -O3 by::

    python -c "from servogen.sim import simulate; print(simulate('paper-circle').metrics())"

A deliberate change of the law, the model or the integration that moves them must update
this file and say why in its commit; a rounding-level change (a different compiler's
contraction of a*b+c) stays far inside 1e-9 px.
"""

from __future__ import annotations

import pytest

from servogen.sim import simulate

PINNED = {
    "paper-circle": {
        "tracking_max_px": [0.3772129055058997, 0.045476250998490286],
        "observation_max_px": [0.019307155342005444, 0.003473929061300396],
        "theta_hat_final_0": 0.29264007174448414,
    },
    "paper-circle-45": {
        "tracking_max_px": [0.36498547285330574, 0.2674176104418109],
        "observation_max_px": [0.023680721120484804, 0.015288440337940301],
        "theta_hat_final_0": 0.3445016115284346,
    },
    "paper-circle-misaligned": {
        "tracking_max_px": [0.5187369591620268, 0.2663191450254203],
        "observation_max_px": [0.047982721102869164, 0.11689573076620263],
        "theta_hat_final_0": 0.45399767782760325,
    },
    "paper-circle/nonadaptive": {
        "tracking_max_px": [0.7070482875292896, 1.404795333319953],
        "observation_max_px": [0.017533074440166274, 0.04322363644141092],
        "theta_hat_final_0": 0.10226875,
    },
    "paper-circle-elbow-up": {
        "tracking_max_px": [0.47257210813427264, 0.1807704045117191],
        "observation_max_px": [0.019627101714348782, 0.00939159820515556],
        "theta_hat_final_0": 0.14156183852536666,
    },
}

TOL_PX = 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(PINNED))
def test_paper_numbers_are_pinned(case):
    name, _, law = case.partition("/")
    r = simulate(name, progress=False, **({"law": law} if law else {}))
    assert r.status == "ok" and r.meta["path"] == "fused"
    m, want = r.metrics(), PINNED[case]
    for key in ("tracking_max_px", "observation_max_px"):
        assert m[key] == pytest.approx(want[key], abs=TOL_PX, rel=0), key
    assert m["theta_hat_final"][0] == pytest.approx(want["theta_hat_final_0"], abs=1e-9, rel=0)
