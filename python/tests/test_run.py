"""imstwin.run / compare against the CLI, bad arguments, controller errors."""

import json
import math
import subprocess

import pytest

import imstwin
from mcap.reader import make_reader

from conftest import FLAT, SHORT, without_wall_clock


def cli_metrics(cli, tmp_path, controller, sets):
    out = tmp_path / f"{controller}.json"
    args = [str(cli), "run", str(FLAT), "--controller", controller, "--metrics", str(out)]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, capture_output=True)
    return json.loads(out.read_text())


SETS = ["duration=2.0", "snapshots.times=[]", "seed=7"]


@pytest.mark.parametrize("controller", ["c1", "pid"])
def test_run_matches_cli_bit_for_bit(cli, tmp_path, controller):
    want = cli_metrics(cli, tmp_path, controller, SETS)
    got = imstwin.run(FLAT, controller, dict(SHORT, seed=7))
    # json.loads of both sides: every float compared exactly.
    assert without_wall_clock(got) == without_wall_clock(want)
    assert got["controller"] == controller and got["seed"] == 7


def test_compare_matches_cli_and_writes_its_files(cli, tmp_path):
    class Hold:
        name = "hold"

        def reset(self, joint, nominal):
            pass

        def tick(self, joint, m, r):
            return (0.0, 0.0)

    got = imstwin.compare(FLAT, ["c1", Hold()], SHORT, out_dir=tmp_path / "cmp")
    want = cli_metrics(cli, tmp_path, "c1", SETS[:2])
    assert without_wall_clock(got["c1"]) == without_wall_clock(want)
    written = json.loads((tmp_path / "cmp" / "metrics.json").read_text())
    assert list(written) == ["c1", "hold"] and written["hold"]["controller"] == "hold"
    assert "hold" in (tmp_path / "cmp" / "table.md").read_text()
    logged = mcap_metrics(tmp_path / "cmp" / "hold.mcap")
    assert logged["controller"] == "hold" and logged["joints"] == got["hold"]["joints"]


def test_dict_scenario_is_the_file(tmp_path, monkeypatch):
    """A dict goes through the same parser: the same run as the file."""
    import tomllib

    d = tomllib.loads(FLAT.read_text())
    # Relative mjcf paths of a dict resolve against the current directory.
    monkeypatch.chdir(FLAT.parent)
    got = imstwin.run(d, "c1", SHORT)
    want = imstwin.run(FLAT, "c1", SHORT)
    got.pop("scenario"), want.pop("scenario")
    # The identities agree on what was run (content, model, controller,
    # seed); only the name of the scenario differs, as above.
    gi, wi = got.pop("identity"), want.pop("identity")
    gi.pop("scenario"), wi.pop("scenario")
    assert gi == wi
    assert without_wall_clock(got) == without_wall_clock(want)


def mcap_metrics(path):
    """The metrics.json the recorder attaches when it finishes an MCAP."""
    with open(path, "rb") as f:
        for a in make_reader(f).iter_attachments():
            if a.name == "metrics.json":
                return json.loads(a.data)
    raise AssertionError(f"{path} has no metrics.json attachment")


def test_bad_controller_name_raises_value_error_with_the_cli_message(cli):
    with pytest.raises(ValueError) as e:
        imstwin.run(FLAT, "lqr", SHORT)
    p = subprocess.run([str(cli), "run", str(FLAT), "--controller", "lqr"], capture_output=True, text=True)
    assert p.returncode == 2
    assert str(e.value) in p.stderr and "allowed: c1" in str(e.value)


def test_bad_override_raises_value_error_naming_the_key(cli):
    with pytest.raises(ValueError) as e:
        imstwin.run(FLAT, "c1", {"duration": -1.0})
    p = subprocess.run([str(cli), "run", str(FLAT), "--set", "duration=-1.0"], capture_output=True, text=True)
    assert p.returncode == 2 and str(e.value) in p.stderr and "duration" in str(e.value)


def test_object_without_tick_is_a_value_error():
    with pytest.raises(ValueError, match="has no reset"):
        imstwin.run(FLAT, object(), SHORT)


class Boom(Exception):
    pass


class FailsAt:
    """Holds the valves closed, then raises in tick at t >= t_fail."""

    def __init__(self, t_fail):
        self.t_fail = t_fail
        self.ticks = 0

    def reset(self, joint, nominal):
        pass

    def tick(self, joint, m, r):
        self.ticks += 1
        if m.t >= self.t_fail:
            raise Boom(f"at {m.t}")
        return (0.0, 0.0)


def test_exception_in_tick_surfaces_with_its_type_and_traceback(tmp_path):
    c = FailsAt(0.5)
    out = tmp_path / "fail.mcap"
    with pytest.raises(Boom) as e:
        imstwin.run(FLAT, c, SHORT, out=out)
    # The traceback reaches into tick itself.
    assert any(f.name == "tick" for f in e.traceback)
    # The run stopped at the next step: tick was not called again after the
    # failure (3 joints, 100 Hz, 0.5 s -> 50 ticks each before it, then one).
    assert c.ticks == 3 * 50 + 1
    # The MCAP was finished (renamed from .partial); its metrics say the run
    # FAILED (not interrupted: no signal stopped it), naming the exception.
    assert out.exists() and not (tmp_path / "fail.mcap.partial").exists()
    logged = mcap_metrics(out)
    assert logged["controller"] == "failsat" and logged["interrupted"] is False
    assert "Boom: at 0.5" in logged["failure"] and "tick() of joint boom" in logged["failure"], logged["failure"]


def test_exception_in_reset_surfaces():
    class BadReset:
        def reset(self, joint, nominal):
            raise KeyError(joint)

        def tick(self, joint, m, r):
            return (0.0, 0.0)

    with pytest.raises(KeyError):
        imstwin.run(FLAT, BadReset(), SHORT)


def test_tick_sees_the_sampled_sensors_and_the_reference():
    seen = {}

    class Spy:
        def reset(self, joint, nominal):
            seen.setdefault("nominal", {})[joint] = nominal

        def tick(self, joint, m, r):
            seen.setdefault(joint, []).append((m.t, m.position_m, m.p_a_pa, r.position_m))
            return (0.0, 0.0)

    imstwin.run(FLAT, Spy(), SHORT)
    sc = imstwin.load(FLAT, SHORT)
    dt = sc["sim"]["control_dt"]
    for j in ["boom", "arm", "bucket"]:
        ts = [t for t, *_ in seen[j]]
        # One tick per control period over the 2 s.
        assert len(ts) == round(2.0 / dt)
        assert all(math.isclose(b - a, dt, rel_tol=1e-9) for a, b in zip(ts, ts[1:]))
        nom = seen["nominal"][j]
        assert nom["dt_s"] == dt
        assert all(0.0 <= x <= nom["stroke_m"] for _, x, _, _ in seen[j])


def test_trace_is_the_run_decimated():
    """The 50 Hz trace is the steps the metrics count (t_0 .. t_{N-1}) plus
    the final state at t_N, which the metrics do not count (a step's sample
    is taken at its start): below the end its largest tracking error cannot
    exceed the metrics' max_abs_deg, and its times are the 50 Hz grid from 0
    to the end."""
    m, tr = imstwin.run(FLAT, "c1", SHORT, trace=True)
    t = list(tr["t_s"])
    assert t[0] == 0.0 and len(t) == 2.0 * 50 + 1
    assert all(math.isclose(b - a, 0.02, abs_tol=1.5e-3) for a, b in zip(t, t[1:]))
    assert sorted(tr["joints"]) == ["arm", "boom", "bucket"]
    for j, sig in tr["joints"].items():
        worst = max(abs(a - b) for a, b in zip(sig["q_deg"][:-1], sig["q_ref_deg"][:-1]))
        assert 0.0 < worst <= m["joints"][j]["max_abs_deg"] * (1 + 1e-12), j
    # Without trace the result is the metrics alone, the same numbers.
    assert without_wall_clock(imstwin.run(FLAT, "c1", SHORT)) == without_wall_clock(m)


def mcap_messages(path, topic):
    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


class Reporting:
    """Valves closed; reports telemetry derived from what it saw."""

    name = "reporting"

    def reset(self, joint, nominal):
        pass

    def tick(self, joint, m, r):
        tel = {
            "velocity_estimate_m_s": 0.25,
            "funnel_upper_m": 0.002,
            "funnel_lower_m": -0.003,
            "mode": -2,
            "funnel_violations": 7,
        }
        return (0.0, 0.0, tel)


def test_python_telemetry_lands_in_the_mcap_control_channel(tmp_path):
    out = tmp_path / "tel.mcap"
    m, tr = imstwin.run(FLAT, Reporting(), SHORT, out=out, trace=True)
    msgs = mcap_messages(out, "/control/arm")
    assert len(msgs) > 100
    # /control carries mm, mm/s (recorder.rs): the reported values, scaled.
    assert all(x["funnel_upper_mm"] == 2.0 and x["funnel_lower_mm"] == -3.0 for x in msgs)
    assert all(x["mode"] == -2.0 and x["funnel_violations"] == 7.0 for x in msgs)
    # (the tick at t = 0 runs before the first record: every record has it)
    assert all(x["velocity_estimate_mm_s"] == 250.0 for x in msgs)
    # The trace and the metrics see it too.
    assert all(v == 2.0 for v in tr["joints"]["boom"]["funnel_upper_mm"])
    assert m["joints"]["boom"]["funnel_violations"] == 7


def test_bad_telemetry_is_a_value_error_naming_the_key():
    class Bad(Reporting):
        def tick(self, joint, m, r):
            return (0.0, 0.0, {"velocity_m_s": 1.0})

    with pytest.raises(ValueError, match="unknown key 'velocity_m_s'; allowed: .*velocity_estimate_m_s"):
        imstwin.run(FLAT, Bad(), SHORT)

    class NotFinite(Reporting):
        def tick(self, joint, m, r):
            return (0.0, 0.0, {"s1": float("nan")})

    with pytest.raises(ValueError, match="'s1' = nan: a finite float"):
        imstwin.run(FLAT, NotFinite(), SHORT)


PLOTS = ["tracking_boom.png", "tracking_arm.png", "tracking_bucket.png"]


def test_compare_writes_the_cli_compare_files_and_plots(cli, tmp_path):
    """The same files as `imstwin compare`, PNGs included (the CLI's own
    plot functions), with a Python controller among the built-ins."""
    ours = tmp_path / "py"
    imstwin.compare(FLAT, ["c1", Reporting()], SHORT, out_dir=ours)
    theirs = tmp_path / "cli"
    args = [str(cli), "compare", str(FLAT), "--controllers", "c1,pid", "--out-dir", str(theirs)]
    for s in SETS[:2]:
        args += ["--set", s]
    subprocess.run(args, check=True, capture_output=True)
    cli_pngs = sorted(p.name for p in theirs.glob("*.png"))
    assert set(PLOTS) <= set(cli_pngs)
    assert sorted(p.name for p in ours.glob("*.png")) == cli_pngs
    for name in cli_pngs:
        assert (ours / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "reporting" in (ours / "table.md").read_text()


def test_compare_stops_at_a_python_exception_and_keeps_what_ran(tmp_path):
    out = tmp_path / "cmp"
    with pytest.raises(Boom):
        imstwin.compare(FLAT, ["pid", FailsAt(0.3), "c1"], SHORT, out_dir=out)
    written = json.loads((out / "metrics.json").read_text())
    # The failed run is in metrics.json marked failed; c1 after it never ran.
    assert sorted(written) == ["failsat", "pid"]
    assert "Boom" in written["failsat"]["failure"] and written["pid"]["failure"] is None
    assert (out / "failsat.mcap").exists() and not (out / "c1.mcap").exists()
    assert all((out / p).exists() for p in PLOTS)
