"""The packaged end-to-end example (``servogen identify-demo``) at reduced size: 5 s
excitations of 4 harmonics on the MuJoCo plant of the PUMA 560 with motors, noisy
records, OLS/WLS/SDP, and ``puma560-slotine-li`` from the identified parameters."""

from __future__ import annotations

import json

import numpy as np
import pytest

from servogen.identify.demo import QUICK, run_demo


@pytest.mark.slow
def test_identify_demo_end_to_end(tmp_path):
    out = tmp_path / "demo"
    s = run_demo(out, QUICK, log=None)
    for name in ("excitation.toml", "held_out.toml", "excitation.csv", "held_out.csv", "run_excitation.toml",
                 "slotine_li_identified.toml", "summary.json", "summary.md", "timing.json", "tracking.png",
                 "identified_sdp/theta.json", "identified_sdp/identified.toml", "identified_sdp/validation.png"):
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text())["methods"]["sdp"]["theta"] == s["methods"]["sdp"]["theta"]
    sdp = s["methods"]["sdp"]
    # the noise justifies: 1 % torque noise over 5000 samples of 6 joints and 48 parameters
    # predicts the held-out torque within a fraction of the noise (a wrong parameter of the
    # size of the wrist's ~0.2 kg m^2 would be many times the noise)
    assert max(sdp["held_out_rms_over_noise_vs_noise_free_torque"]) < 1.0
    assert max(sdp["held_out_rms_over_noise"]) < 1.3
    assert sdp["parameters"]["max_relative_error_large"] < 0.1       # the 13 largest base parameters
    theta, truth = np.array(sdp["theta"]), np.array(s["theta_true"])
    assert np.linalg.norm(theta - truth) / np.linalg.norm(truth) < 0.01
    assert sdp["mass_matrix_positive_definite_share"] == 1.0 and sdp["configurations"] == 10_000
    assert sdp["non_psd_links"] == [] and min(sdp["rotor_inertia"]) >= 0
    # the rotor inertias are the motors' Jm G^2 (0.78, 2.32, 0.58, 0.19, 0.17, 0.19) within
    # what the link inertias about the same axes leave undetermined
    np.testing.assert_allclose(sdp["rotor_inertia"][1:], [2.32, 0.58, 0.19, 0.17, 0.19], rtol=0.2)
    # Slotine-Li from the identified parameters: starts 1 % from the truth, converges
    sl = s["slotine_li"]
    assert sl["identified"]["theta_error_start"] < 0.01 < 0.4 < sl["packaged"]["theta_error_start"]
    assert max(sl["identified"]["joint_error_max_after_settle"]) < 2e-3
    assert max(sl["identified"]["joint_error_max_after_settle"][:3]) < max(sl["packaged"]["joint_error_max_after_settle"][:3])
