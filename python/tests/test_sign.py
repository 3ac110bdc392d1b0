"""One sign convention: error = measured (or true) minus reference, in the
MCAP, the Parquet export, read_mcap, the trace, the metrics and the
Gymnasium observation and info (docs/mcap.md, "Sign convention").

The run: the machine starts at a pose displaced from a constant joint
reference (boom +3 deg, arm -3 deg, bucket +4 deg) and holds it with its
valves closed, so every joint's error is the displacement, with its sign,
for the whole run (the closed cylinders sag by far less than a degree)."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader

import imstwin
from imstwin.gym import ExcavatorEnv

from conftest import ROOT

OFFSET_DEG = {"boom": 3.0, "arm": -3.0, "bucket": 4.0}
HOLD = {
    "description": "hold a pose displaced from a constant reference",
    "duration": 0.5,
    "seed": 3,
    "machine": {"mjcf": str(ROOT / "mjcf" / "scene.xml")},
    "trajectory": {
        "kind": "joint",
        "waypoints": [
            {"t": 0.0, "boom_deg": 0.0, "arm_deg": 0.0, "bucket_deg": 0.0},
            {"t": 0.5, "boom_deg": 0.0, "arm_deg": 0.0, "bucket_deg": 0.0},
        ],
    },
    "initial": {"pose_deg": [OFFSET_DEG["boom"], OFFSET_DEG["arm"], OFFSET_DEG["bucket"]]},
}


class Closed:
    """Every valve closed: the machine holds where it starts."""

    name = "closed"

    def reset(self, joint, nominal):
        pass

    def tick(self, joint, measurement, reference):
        return (0.0, 0.0)


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    d = tmp_path_factory.mktemp("sign")
    mcap = d / "hold.mcap"
    m, tr = imstwin.run(HOLD, Closed(), out=mcap, trace=True)
    assert m["failure"] is None
    return d, mcap, m, tr


def piston_sign(joint):
    """The sign of the true piston error x - x_ref at the end of the hold,
    from the Sim's privileged state (its own fields, no error computed)."""
    sim = imstwin.Sim(HOLD)
    _, info = sim.reset()
    while not sim.done:
        _, info = sim.step(np.zeros(2 * len(sim.joints)))
    p = info["privileged"]["joints"][joint]
    return np.sign(p["x_m"] - p["x_ref_m"])


def control_messages(mcap, joint):
    with open(mcap, "rb") as f:
        return [
            json.loads(msg.data)
            for _, ch, msg in make_reader(f).iter_messages(topics=[f"/control/{joint}"])
        ]


@pytest.mark.parametrize("joint", list(OFFSET_DEG))
def test_every_output_says_measured_minus_reference(held, joint):
    d, mcap, m, tr = held
    off = OFFSET_DEG[joint]
    sx = piston_sign(joint)
    assert sx != 0

    # The MCAP, read by the mcap package: error = truth - reference, and
    # the angle's sign is the displacement's.
    msgs = control_messages(mcap, joint)[10:]
    assert msgs
    for c in msgs:
        assert abs(c["error_mm"] - (c["truth_mm"] - c["reference_mm"])) <= 2e-3
        assert np.sign(c["error_mm"]) == sx
        assert abs(c["error_deg"] - off) < 0.5

    # The Parquet export (the library's, without the CLI) and read_mcap.
    import pandas as pd

    imstwin.export(mcap, d / "tables")
    pq = pd.read_parquet(d / "tables" / f"control.{joint}.parquet")
    frames = imstwin.read_mcap(mcap)
    for df in (pq, frames[f"control.{joint}"]):
        late = df[df["t_s"] >= 0.1]
        assert (np.sign(late["error_mm"]) == sx).all()
        assert (abs(late["error_deg"] - off) < 0.5).all()
        assert np.allclose(late["error_mm"], late["truth_mm"] - late["reference_mm"], atol=2e-3)

    # The trace (run(trace=True)): piston position minus reference.
    t = tr["t_s"]
    e = tr["joints"][joint]["error_mm"][t >= 0.1]
    assert (np.sign(e) == sx).all()
    q = tr["joints"][joint]
    assert (abs((q["q_deg"] - q["q_ref_deg"])[t >= 0.1] - off) < 0.5).all()

    # The metrics: the signed mean errors, true and measured.
    j = m["joints"][joint]
    assert abs(j["mean_error_deg"] - off) < 0.5
    assert abs(j["measured_mean_error_deg"] - off) < 0.5

    # The Gymnasium env: the observation's error_mm (measured - reference)
    # and info["tracking_error_deg"] (true - reference).
    env = ExcavatorEnv(HOLD, dtype=np.float64)
    obs, info = env.reset(seed=3)
    names = env.observation_names
    i = names.index(f"{joint}.error_mm")
    pos, ref = names.index(f"{joint}.position_m"), names.index(f"{joint}.ref_position_m")
    k = env.joints.index(joint)
    trunc = False
    n = 0
    while not trunc:
        obs, _, term, trunc, info = env.step(np.zeros(6))
        assert not term
        n += 1
        if n < 10:
            continue
        assert np.sign(obs[i]) == sx
        assert abs(obs[i] - (obs[pos] - obs[ref]) * 1e3) < 1e-6
        assert abs(info["tracking_error_deg"][k] - off) < 0.5
