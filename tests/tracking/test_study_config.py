"""Every field of StudyConfig is checked for type and range at construction (bools are not numbers, strings are not
numbers, numpy scalars are numbers), with a TrackingError naming the field; run_study takes only a StudyConfig."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study

NOT_A_NUMBER = [None, "0.5", True, [0.5], math.nan, math.inf, 1j]
NOT_A_FLAG = ["no", "yes", 0, 1, None, 1.0]
NOT_AN_INTEGER = [None, "3", True, 3.0, np.float64(3), -1]
NOT_A_NAME = [None, 5, True, "", "nope", ["platoon"]]

# field: (bad values, good values and their normal form)
TABLE = {
    "scenario": (NOT_A_NAME, [("join", "join")]),
    "method": ([None, 5, ["rtof"], "tdoa", "rtof+"], [("aoa2", "aoa2")]),
    "noise": ([5, True, "medium", "constant"], [(None, "low"), ("high", "high")]),
    "filter": (NOT_A_NAME, [("ukf", "ukf")]),
    "truth": (NOT_A_NAME, [("matched", "matched")]),
    "trials": ([*NOT_AN_INTEGER, 1], [(np.int64(10), 10), (2**40, 2**40)]),
    "variance_seed": (NOT_AN_INTEGER, [(np.uint8(3), 3), (0, 0)]),
    "path": (NOT_A_NAME, [("waveform", "waveform")]),
    "start": ([v for v in NOT_A_NUMBER if v is not None] + [-0.1, "later"],
              [(np.float32(0.5), 0.5), (1, 1.0), ("valid", "valid")]),
    "duration": ([v for v in NOT_A_NUMBER if v is not None] + [0.0, -1.0], [(None, None), (np.float64(0.2), 0.2)]),
    "q_long": ([v for v in NOT_A_NUMBER if v is not None] + [-1e-3], [(None, None), (np.float32(0.25), 0.25)]),
    "q_lat": ([v for v in NOT_A_NUMBER if v is not None] + [-1e-3], [(0, 0.0)]),
    "q_yaw": ([v for v in NOT_A_NUMBER if v is not None] + [-1e-3], [(1e-4, 1e-4)]),
    "initial_sigma": ([None, "abcdef", (1, 2), (0.1,) * 5 + (0.0,), (0.1,) * 5 + (True,), (0.1,) * 5 + ("1",),
                       {"x": 1}], [(np.full(6, 0.5), (0.5,) * 6), ([1] * 6, (1.0,) * 6)]),
    "gate_probability": ([v for v in NOT_A_NUMBER if v is not None] + [0.0, 1.0, 1.5],
                         [(None, None), (np.float32(0.5), 0.5)]),
    "divergence_window": ([*NOT_AN_INTEGER, 0], [(np.int32(50), 50)]),
    "ukf_alpha": ([*NOT_A_NUMBER, 0.0, 1.5, "x"], [(np.float64(0.5), 0.5), (1, 1.0)]),
    "ukf_beta": ([*NOT_A_NUMBER, -1.0], [(0, 0.0), (np.float32(2.0), 2.0)]),
    "ukf_kappa": (NOT_A_NUMBER, [(-1, -1.0), (np.float16(0.5), 0.5)]),
    "matched_variances": (NOT_A_NAME, [("nominal", "nominal")]),
    "matched_input": (NOT_A_FLAG, [(np.bool_(False), False), (True, True)]),
    "scenario_overrides": ([None, "gap=2", 5, [("a",)], [(1, 2)], [("a", 1), ("a", 2)], [("a", [1])]],
                           [({"b": 1, "a": 2}, (("a", 2), ("b", 1))), ((), ())]),
    "allow_invalid": (NOT_A_FLAG, [(np.bool_(True), True)]),
    "cache_dir": ([5, True, "", "  ", b"dir", ["dir"]], [(None, None), (Path("d"), "d"), ("d", "d")]),
    "compute_pcrlb": (NOT_A_FLAG, [(False, False)]),
    "seed": (NOT_AN_INTEGER, [(np.int64(7), 7)]),
    "coupling": (NOT_A_NAME, [("loose", "loose")]),
    "r_scale": ([*NOT_A_NUMBER, 0.0, -1.0], [(np.float32(2.0), 2.0), (3, 3.0)]),
    "qrx": (NOT_A_NAME, [("aperture", "aperture")]),
    "r_correction": (NOT_A_FLAG, [(False, False)]),
    "dropout": ([*NOT_A_NUMBER, -0.1, 1.1], [(np.float64(0.25), 0.25), (0, 0.0), (1, 1.0)]),
    "outliers": ([*NOT_A_NUMBER, -0.1, 1.1], [(np.float32(0.5), 0.5)]),
    "outlier_sigma": ([*NOT_A_NUMBER, 0.0, -3.0], [(np.int64(5), 5.0)]),
    "reinitiate": (NOT_A_FLAG, [(np.bool_(False), False)]),
    "particles": ([*NOT_AN_INTEGER, 49, 1_000_001], [(np.int64(250), 250), (50, 50)]),
    "aoa1_dt": ([*NOT_A_NUMBER, 0.0, -0.005, 0.007],
                [(np.float64(0.1), 0.1), (np.float32(0.015), float(np.float32(0.015)))]),
}
# a field that only makes sense with another one set
CONTEXT = {"noise": {}, "trials": {"r_correction": False}}


def test_the_table_covers_every_field():
    assert set(TABLE) == {f.name for f in dataclasses.fields(StudyConfig)}


BAD = [pytest.param(name, value, id=f"{name}={value!r}") for name, (bad, _) in TABLE.items() for value in bad]
GOOD = [pytest.param(name, value, normal, id=f"{name}={value!r}") for name, (_, good) in TABLE.items()
        for value, normal in good]


@pytest.mark.parametrize("name,value", BAD)
def test_a_bad_field_is_refused_naming_it(name, value):
    with pytest.raises(TrackingError) as info:
        StudyConfig(**{**CONTEXT.get(name, {}), name: value})
    message = str(info.value)
    assert message.startswith(name) or f" {name} " in message, message
    assert "got" in message or repr(value) in message, message


@pytest.mark.parametrize("name,value,normal", GOOD)
def test_a_good_field_is_taken_in_its_normal_form(name, value, normal):
    config = StudyConfig(**{**CONTEXT.get(name, {}), name: value})
    got = getattr(config, name)
    assert got == normal and type(got) is type(normal), (got, normal)
    hash(config)                                # the config is a cache key


def test_trials_below_four_need_r_correction_off():
    with pytest.raises(TrackingError, match="trials must be >= 4 with r_correction=True"):
        StudyConfig(trials=3)
    assert StudyConfig(trials=3, r_correction=False).trials == 3


@pytest.mark.parametrize("config", [{"scenario": "platoon"}, None, "platoon", object()],
                         ids=["dict", "None", "str", "object"])
def test_run_study_takes_only_a_study_config(config):
    with pytest.raises(TrackingError, match="config must be a tracking.StudyConfig"):
        run_study(config, 0)
