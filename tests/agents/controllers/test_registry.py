"""The controller registry as a table of records (``agents.controllers.registry``): every list is derived from the
records, a factory gets only what its record names, and a new record is no residual base and in no benchmark."""
from __future__ import annotations

import pytest

from agents.benchmark.aggregates import ANCHORS, CEILING
from agents.benchmark.run import CLASSIC_CONTROLLERS
from agents.controllers import (
    CLASSIC,
    CONTROLLERS,
    PRIVILEGED,
    RECORDS,
    REGISTRY,
    RESIDUAL_BASES,
    ControllerRecord,
    controller_help,
    make_classic,
)
from agents.controllers.pid import ZNPID
from maglev_env.core import make_config
from maglev_env.params import ParameterError


def test_every_list_is_the_records():
    assert CLASSIC == ("paper-pid", "zn-pid", "gap-pid", "lqr", "mpc", "ltv-lqg")
    assert PRIVILEGED == ("oracle",) and CONTROLLERS == CLASSIC + PRIVILEGED
    assert RESIDUAL_BASES == ("zn-pid", "gap-pid", "lqr", "mpc")
    assert CLASSIC_CONTROLLERS == ("zn-pid", "gap-pid", "lqr", "mpc", "ltv-lqg", "oracle")
    assert ANCHORS == ("gap-pid", "lqr", "mpc") and CEILING == "oracle"
    assert [r.name for r in RECORDS] == list(REGISTRY) == list(CONTROLLERS)
    assert {r.kind for r in RECORDS} == {"sensor-only", "model-based causal", "privileged"}
    assert controller_help().endswith("oracle (privileged, clairvoyant ceiling)")


def test_a_new_record_is_no_residual_base_and_in_no_benchmark():
    new = ControllerRecord("new-pid", ZNPID, "sensor-only", "a new one")
    assert not new.residual_base and not new.in_benchmark and new.needs == ()
    with pytest.raises(ValueError, match="kind"):
        ControllerRecord("bad", ZNPID, "clairvoyant", "")
    with pytest.raises(ValueError, match="privileged"):
        ControllerRecord("bad", ZNPID, "privileged", "", residual_base=True)


def test_a_factory_gets_only_what_its_record_names():
    config = make_config({"vehicle": "MG-1"})
    vehicle = config.vehicles[0]
    with pytest.raises(ParameterError, match="kp is required"):
        make_classic("paper-pid", vehicle, config)
    assert make_classic("paper-pid", vehicle, config, kp=100.0) is not None
    with pytest.raises(ParameterError, match="only apply"):
        make_classic("gap-pid", vehicle, config, kp=100.0)
    seen = {}
    record = ControllerRecord("probe", lambda scales, **kw: seen.update(kw) or object(), "model-based causal", "",
                              needs=("config",))
    record.build(vehicle, config)
    assert set(seen) == {"config"} and seen["config"] is config
