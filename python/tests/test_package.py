"""The package on its own: the shipped scenarios and MJCF in the wheel,
names that resolve outside a checkout, export and read_mcap without the
CLI, progress, overrides that shorten a run, and every example of
docs/python.md and examples/ run as written."""

import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import imstwin

from conftest import FLAT, ROOT, SHORT, without_wall_clock


def clean_env():
    """The environment of a newcomer: no IMSTWIN_HOME, no checkout on the
    path."""
    env = dict(os.environ)
    env.pop("IMSTWIN_HOME", None)
    env.pop("PYTHONPATH", None)
    return env


# -- the data in the wheel ------------------------------------------------


def test_the_package_carries_the_shipped_files():
    data = imstwin.data_dir()
    assert data.is_dir() and ROOT not in data.resolve().parents, "imported from the checkout, not the installed wheel"
    for rel in ["scenarios/flat-ground.toml", "scenarios/heldout/minimal.toml", "mjcf/scene.xml", "mjcf/excavator.xml"]:
        assert (data / rel).read_bytes() == (ROOT / rel).read_bytes(), rel
    # Every shipped scenario and MJCF is in it.
    for folder in ["scenarios", "mjcf"]:
        want = {p.relative_to(ROOT / folder) for p in (ROOT / folder).rglob("*") if p.is_file()}
        have = {p.relative_to(data / folder) for p in (data / folder).rglob("*") if p.is_file()}
        assert want <= have, sorted(want - have)


def test_scenarios_lists_the_shipped_scenarios_only():
    names = imstwin.scenarios()
    for n in ["flat-ground", "dig-cycle", "complex", "heldout/minimal", "paper/flat-ground", "calibration/excitation"]:
        assert n in names
    # Fit files and maps are not scenarios.
    assert "calibration/fit" not in names and "calibration/twin-mcap.map" not in names
    # Each name runs as a scenario.
    sc = imstwin.load("heldout/minimal")
    assert sc["duration"] > 0


OUTSIDE = r"""
import json, sys, warnings
import gymnasium, imstwin, imstwin.gym
names = imstwin.scenarios()
m = imstwin.run("flat-ground", "c1", {"duration": 0.3})
env = gymnasium.make("imstwin/Excavator-v0")
obs, info = env.reset(seed=0)
obs, r, term, trunc, info = env.step(env.action_space.sample())
print(json.dumps({"names": names, "mae": m["joints"]["boom"]["mae_deg"],
                  "scene": str(imstwin.find_shipped("mjcf/scene.xml")),
                  "steps": env.spec.max_episode_steps, "obs": len(obs)}))
"""


def test_names_resolve_outside_a_checkout(tmp_path):
    r = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", OUTSIDE],
        cwd=tmp_path,
        env=clean_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert "flat-ground" in got["names"]
    assert got["mae"] > 0
    assert Path(got["scene"]).resolve() == (imstwin.data_dir() / "mjcf" / "scene.xml").resolve()
    assert got["steps"] == 1200 and got["obs"] == 23


# -- export and read_mcap -------------------------------------------------


@pytest.fixture(scope="module")
def c1_mcap(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "c1.mcap"
    imstwin.run(FLAT, "c1", dict(SHORT, duration=1.0, seed=7), out=out)
    return out


def test_export_writes_the_clis_tables(c1_mcap, cli, tmp_path):
    files = imstwin.export(c1_mcap, tmp_path / "py")
    subprocess.run([cli, "export", str(c1_mcap), "--format", "parquet", "--out", str(tmp_path / "cli")], check=True, capture_output=True)
    assert sorted(f.name for f in files) == sorted(p.name for p in (tmp_path / "cli").iterdir())
    for f in files:
        assert f.read_bytes() == (tmp_path / "cli" / f.name).read_bytes(), f.name
    csv = imstwin.export(c1_mcap, tmp_path / "csv", format="csv")
    assert all(f.suffix == ".csv" for f in csv) and len(csv) == len(files)
    with pytest.raises(ValueError, match="allowed are parquet, csv"):
        imstwin.export(c1_mcap, tmp_path / "x", format="xlsx")


def test_read_mcap_equals_the_parquet_bit_for_bit(c1_mcap, tmp_path):
    import pandas as pd

    frames = imstwin.read_mcap(c1_mcap)
    imstwin.export(c1_mcap, tmp_path)
    assert sorted(frames) == sorted(p.stem for p in tmp_path.glob("*.parquet"))
    for name, df in frames.items():
        pq = pd.read_parquet(tmp_path / f"{name}.parquet")
        assert list(df.columns) == list(pq.columns), name
        for c in df.columns:
            a, b = df[c], pq[c]
            if a.dtype == "float64":
                x, y = a.to_numpy(), b.to_numpy(dtype="float64")
                assert np.array_equal(x.view(np.int64)[~np.isnan(x)], y.view(np.int64)[~np.isnan(y)]), (name, c)
                assert np.array_equal(np.isnan(x), np.isnan(y)), (name, c)
            else:
                assert a.astype(object).where(a.notna(), None).tolist() == b.astype(object).where(b.notna(), None).tolist(), (name, c)
    ctl = frames["control.boom"]
    assert str(ctl["mode"].dtype) == "Int64" and str(ctl["funnel_violations"].dtype) == "Int64"
    assert ctl.attrs["units"]["error_mm"] == "mm"
    assert ctl.attrs["metadata"]["controller"] == "c1"
    assert ctl.attrs["source"]["channel"] == "/control/boom"


def test_read_mcap_values_are_the_messages(c1_mcap):
    """Against the independent reader: every u_a of /control/boom, bit for bit."""
    from mcap.reader import make_reader

    with open(c1_mcap, "rb") as f:
        msgs = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/control/boom"])]
    df = imstwin.read_mcap(c1_mcap)["control.boom"]
    assert len(df) == len(msgs)
    assert df["u_a"].tolist() == [m["u_a"] for m in msgs]
    assert df["error_mm"].tolist() == [m["error_mm"] for m in msgs]


# -- progress -------------------------------------------------------------


def test_progress_reports_the_run_and_changes_nothing():
    calls = []
    m = imstwin.run(FLAT, "c1", dict(SHORT, seed=7), progress=lambda c, t, d: calls.append((c, t, d)))
    plain = imstwin.run(FLAT, "c1", dict(SHORT, seed=7))
    assert without_wall_clock(m) == without_wall_clock(plain)
    names, ts, ds = zip(*calls)
    assert set(names) == {"c1"} and set(ds) == {2.0}
    assert list(ts) == sorted(ts) and ts[0] == 0.0 and ts[-1] == 2.0
    # About every 1 % of the duration (the control ticks: 10 ms = 0.5 %).
    assert 90 <= len(calls) <= 110
    assert max(np.diff(ts)) <= 0.02 + 1e-9


def test_progress_of_compare_and_a_python_controller_and_the_bar(capsys):
    class Zero:
        def reset(self, joint, nominal):
            pass

        def tick(self, joint, m, r):
            return (0.0, 0.0)

    calls = []
    got = imstwin.compare(FLAT, ["pid", Zero()], SHORT, progress=lambda c, t, d: calls.append((c, t)))
    plain = imstwin.compare(FLAT, ["pid", Zero()], SHORT)
    for c in ("pid", "zero"):
        assert without_wall_clock(got[c]) == without_wall_clock(plain[c])
    assert [c for c, _ in calls if _ == 2.0] == ["pid", "zero"]
    assert {c for c, _ in calls} == {"pid", "zero"}
    imstwin.run(FLAT, "pid", dict(SHORT, duration=0.5), progress=True)
    err = capsys.readouterr().err
    assert "pid" in err and "100 %" in err and "0.5/0.5 s simulated" in err


def test_an_exception_in_progress_ends_the_run(tmp_path):
    def boom(c, t, d):
        if t > 0.5:
            raise KeyError("stop here")

    with pytest.raises(KeyError, match="stop here"):
        imstwin.run(FLAT, "c1", SHORT, out=tmp_path / "p.mcap", progress=boom)
    from test_run import mcap_metrics

    failure = mcap_metrics(tmp_path / "p.mcap")["failure"]
    assert "the progress callback raised at t = " in failure and "stop here" in failure, failure
    with pytest.raises(ValueError, match="progress"):
        imstwin.run(FLAT, "c1", SHORT, progress=3)


# -- overrides that shorten a run ----------------------------------------


def test_a_shorter_run_drops_the_snapshots_past_its_end():
    with pytest.warns(UserWarning, match=r"snapshots at 3\.5 s, 7\.58 s are dropped"):
        m = imstwin.run(FLAT, "c1", {"duration": 2.0})
    assert m["duration_s"] == pytest.approx(2.0)
    with pytest.warns(UserWarning, match=r"7\.58 s are dropped"):
        sc = imstwin.load(FLAT, {"duration": 5.0})
    assert sc["snapshots"]["times"] == [0.0, 3.5]
    with pytest.warns(UserWarning):
        sim = imstwin.Sim(FLAT, {"duration": 1.0})
    assert sim.duration_s == 1.0
    # Snapshots the overrides set are checked as given; no warning without cause.
    with pytest.raises(ValueError, match=r"snapshots.times\[0\]"):
        imstwin.load(FLAT, {"duration": 2.0, "snapshots.times": [5.0]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        imstwin.load(FLAT, {"duration": 8.0})


# -- the docs' examples, as written ---------------------------------------


def python_blocks(md: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", md.read_text(), flags=re.S)


def run_python(code: str, cwd: Path, args=(), timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *(["-c", code] if code else []), *args],
        cwd=cwd,
        env=clean_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


BLOCKS = python_blocks(ROOT / "docs" / "python.md")


def test_docs_have_examples():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_every_example_of_docs_python_md_runs(k, tmp_path):
    """Each ```python block on its own, in an empty folder outside the
    checkout (the shipped scenarios by name)."""
    r = run_python(BLOCKS[k], tmp_path)
    assert r.returncode == 0, f"block {k}:\n{BLOCKS[k]}\n{r.stderr}"


def test_examples_run_as_written(tmp_path):
    ex = ROOT / "examples"
    r = run_python("", tmp_path, [str(ex / "python_sliding_mode.py"), "0.5", str(tmp_path / "smc")])
    assert r.returncode == 0, r.stderr
    assert "smc" in r.stdout and (tmp_path / "smc" / "tracking_boom.png").is_file()
    # The compare folder the figure script reads, then the script itself.
    imstwin.compare(FLAT, ["c1", "pid"], dict(SHORT, duration=1.0), out_dir=tmp_path / "cmp")
    r = run_python("", tmp_path, [str(ex / "figure_error_per_controller.py"), str(tmp_path / "cmp")])
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cmp" / "error_per_controller.png").stat().st_size > 10_000
    r = run_python("", tmp_path, [str(ex / "python_speed.py"), "1"])
    assert r.returncode == 0, r.stderr
    assert "real time" in r.stdout and "periods/s" in r.stdout
    r = run_python("", tmp_path, [str(ex / "vector_speed.py"), "2", "50"])
    assert r.returncode == 0, r.stderr
    assert "speed-up" in r.stdout
    covered = {"python_sliding_mode.py", "figure_error_per_controller.py", "python_speed.py", "vector_speed.py"}
    assert {p.name for p in ex.glob("*.py")} == covered
