"""Several projectors: room frames into the world, the installer's survey, gaps bridged."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from indoorloc.experiments import coverage as cv
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation.sensors_rig import RigConfig, build_sensor_models
from indoorloc.simulation.world import LabWorld, ProjectorSpec


def _beacon(rows):
    return pd.DataFrame(rows, columns=["t", "x", "y", "theta", "room", "var_x", "var_y"])


def test_room_frames_map_into_the_world_through_the_projector_pose():
    world = LabWorld(
        projectors=(ProjectorSpec(0, 0, 0, 0), ProjectorSpec(4.0, 1.0, math.pi / 2, 3))
    )
    b = _beacon([(0.1, 0.5, 0.2, 0.1, 0, 0.01, 0.04), (0.2, 0.5, 0.2, 0.1, 3, 0.01, 0.04)])
    out = cv.fixes_in_world(b, world, offsets={3: (0.1, 0.0, 0.05)})
    assert out.loc[0, ["x", "y", "theta"]].tolist() == pytest.approx([0.5, 0.2, 0.1])
    # room 3: offset off (0.4, 0.2, 0.05), turned by 90 deg, shifted to (4, 1)
    assert out.loc[1, ["x", "y", "theta"]].tolist() == pytest.approx([3.8, 1.4, 0.05 + math.pi / 2])
    # a quarter turn swaps the variances of x and y
    assert out.loc[1, ["var_x", "var_y"]].tolist() == pytest.approx([0.04, 0.01])


def test_a_fix_from_an_unknown_room_is_named():
    world = cv.corridor_world(3.0, n_projectors=2)
    with pytest.raises(ValueError, match=r"room id\(s\) \[7\]"):
        cv.fixes_in_world(_beacon([(0.1, 0, 0, 0, 7, 0.01, 0.01)]), world)


def test_corridor_has_one_room_per_projector_and_checks_its_arguments():
    w = cv.corridor_world(2.5, n_projectors=4)
    assert [(p.x_m, p.room) for p in w.projectors] == [(0.0, 0), (2.5, 1), (5.0, 2), (7.5, 3)]
    with pytest.raises(ValueError, match="10 room IDs"):
        cv.corridor_world(2.0, n_projectors=11)
    with pytest.raises(ValueError, match="spacing_m"):
        cv.corridor_world(0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_survey_finds_each_projectors_tilt_and_the_detectors_yaw(seed):
    # A projector tilted by a few mrad shifts its spots (and the room frame) by
    # spot_offset_m; the detector's image yaw turns every heading. The survey must find
    # both. x tolerance 10 mm: the two spots' heights differ (2 cm flatness over 2.14 m,
    # 0.5 m either side of the mark) by ~3 mm std of the midpoint in x; y, 3 mm:
    # centroid noise (~5 mm a frame and spot) averaged over 20 frames; heading, 6 mrad.
    world = cv.corridor_world(3.0)
    off = cv.survey_rooms(world, seed)
    ns = build_sensor_models(
        RigConfig(sonar=False), PIONEER_3DX, world, np.random.SeedSequence(seed)
    ).northstar
    for k, p in enumerate(world.projectors):
        dx, dy, dth = off[p.room]
        assert dx == pytest.approx(-ns.spot_offset_m[k, 0], abs=0.010)
        assert dy == pytest.approx(-ns.spot_offset_m[k, 1], abs=0.003)
        assert dth == pytest.approx(ns.detector_yaw_rad, abs=0.006)


def test_fusion_bridges_the_gaps_that_northstar_alone_leaves():
    # 2 m apart the discs overlap: Northstar alone meets a 10 cm budget almost everywhere.
    # 8 m apart the detector (120 deg cone, 2.14 m below the ceiling: 3.7 m reach) has
    # gaps with no fix at all, which the EKF crosses on wheels and gyro: a calibrated
    # gyro's heading drift over a ~4 m gap costs centimetres, not the gap's length.
    near = cv.spacing_trial(0, 2.0)
    far = cv.spacing_trial(0, 8.0)
    ns_near = np.array([np.inf if v is None else v for v in near["northstar_error_m"]])
    ns_far = np.array([np.inf if v is None else v for v in far["northstar_error_m"]])
    assert np.mean(ns_near <= cv.BUDGET_M) >= 0.95
    assert np.mean(np.isinf(ns_far)) > 0.2
    assert np.all(np.isfinite(far["ekf_error_m"]))
    assert cv._p95(far["ekf_error_m"]) < 0.2
    assert cv._p95(far["ekf_error_m"]) > cv._p95(near["ekf_error_m"])


def test_largest_spacing_stops_at_the_first_failure():
    study = pd.DataFrame(
        {
            "spacing_m": [2.0, 3.0, 4.0, 5.0],
            "northstar_p95_m": [0.05, 0.2, 0.05, math.inf],
            "ekf_p95_m": [0.01, 0.02, 0.05, 0.2],
        }
    )
    assert cv.largest_spacing(study, budget_m=0.1) == {"northstar": 2.0, "ekf": 4.0}
    assert cv.largest_spacing(study, budget_m=0.001) == {"northstar": None, "ekf": None}


def test_registered_experiment_is_json_with_no_infinities(tmp_path, monkeypatch):
    import json

    from indoorloc import experiments

    monkeypatch.setenv("INDOORLOC_CACHE_DIR", str(tmp_path))
    out = experiments.run("coverage", quick=True)
    text = json.dumps(out, allow_nan=False)  # JSON has no inf: a gap is null
    assert json.loads(text)["budget_m"] == cv.BUDGET_M
    spacing = out["largest_spacing_m"]
    # quick tries 2 m and 6 m: the EKF never allows less than Northstar alone
    assert spacing["ekf"] is not None and spacing["ekf"] >= (spacing["northstar"] or 0.0)
