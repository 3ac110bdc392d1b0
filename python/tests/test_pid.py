"""A Python re-implementation of the built-in `pid` (src/control/pid.rs,
line by line) gives the built-in's metrics: the Python controller path
feeds exactly what a built-in controller sees and applies exactly what it
returns."""

import math

import imstwin
from conftest import FLAT, SHORT, without_wall_clock


class LowPass:
    """valve_layer::LowPass: exact discretisation for a held input."""

    def __init__(self, cutoff_hz):
        self.cutoff_hz = cutoff_hz
        self.value = None

    def step(self, x, dt):
        if not math.isfinite(x):
            return 0.0 if self.value is None else self.value
        if self.value is None:
            y = x
        else:
            a = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * max(dt, 0.0))
            y = self.value + a * (x - self.value)
        self.value = y
        return y

    def get(self):
        return 0.0 if self.value is None else self.value


def clamp(x, lo, hi):
    return min(max(x, lo), hi)


class Joint:
    def __init__(self, p, n):
        self.p, self.n, self.dt = p, n, n["dt_s"]
        self.integral = 0.0
        self.y_filter = LowPass(p["derivative_filter_hz"])
        self.y_f_prev = None
        self.t_prev = None
        self.vel = 0.0
        self.force_lpf = LowPass(p["ff_force_filter_hz"])

    def ff_gain(self, vd, f, ps):
        n, p = self.n, self.p
        if p["velocity_ff_s_per_m"] != "auto":
            return p["velocity_ff_s_per_m"]
        aa, ab = n["area_a_m2"], n["area_b_m2"]
        if not p["load_compensated_ff"]:
            area = aa if vd >= 0.0 else ab
            return area / (n["kv_a"] * math.sqrt(p["ff_dp_pa"]))
        pt = n["tank_pressure_pa"]
        drive = aa * ps - ab * pt - f if vd >= 0.0 else f - aa * pt + ab * ps
        drive = max(drive, 0.05 * aa * max(ps - pt, 1.0e5))
        return math.sqrt((aa * aa * aa + ab * ab * ab) / drive) / n["kv_a"]

    def update(self, m, r):
        p, n = self.p, self.n
        tp = self.t_prev
        dt = m.t - tp if tp is not None and math.isfinite(m.t - tp) and m.t > tp else self.dt
        self.t_prev = m.t
        y = m.position_m if math.isfinite(m.position_m) else self.y_filter.get()
        yd = r.position_m if math.isfinite(r.position_m) else y
        vd = r.velocity_m_s if math.isfinite(r.velocity_m_s) else 0.0
        yf = self.y_filter.step(y, dt)
        if self.y_f_prev is not None:
            self.vel = (yf - self.y_f_prev) / dt
        self.y_f_prev = yf
        e = yd - y
        f_meas = self.force_lpf.step(n["area_a_m2"] * m.p_a_pa - n["area_b_m2"] * m.p_b_pa, dt)
        ps = m.p_s_pa if math.isfinite(m.p_s_pa) and m.p_s_pa > n["tank_pressure_pa"] + 0.5e6 else n["supply_pressure_pa"]
        ff = self.ff_gain(vd, f_meas, ps)
        u_unsat = p["kp_per_m"] * e + self.integral + p["kd_s_per_m"] * (vd - self.vel) + ff * vd
        u = clamp(u_unsat, -1.0, 1.0)
        self.integral += dt * (p["ki_per_m_s"] * e + (u - u_unsat) / p["antiwindup_tracking_s"])
        self.integral = clamp(self.integral, -p["integral_limit"], p["integral_limit"])
        if not math.isfinite(self.integral):
            self.integral = 0.0
        return (u, -u)


class Pid:
    name = "pypid"

    def __init__(self, gains):
        self.gains = gains  # the scenario's [controller.pid] tables
        self.joints = {}

    def reset(self, joint, nominal):
        self.joints[joint] = Joint(self.gains[joint], nominal)

    def tick(self, joint, m, r):
        return self.joints[joint].update(m, r)


def close(a, b, tol, path=""):
    """Every number within `tol` (absolute and relative), every other value equal."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            close(a[k], b[k], tol, f"{path}.{k}")
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=tol, abs_tol=tol) or (math.isnan(a) and math.isnan(b)), f"{path}: {a} vs {b}"
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


def test_python_pid_gives_the_builtin_pid_metrics():
    o = dict(SHORT, seed=3)
    gains = imstwin.load(FLAT, o)["controller"]["pid"]
    want = without_wall_clock(imstwin.run(FLAT, "pid", o))
    got = without_wall_clock(imstwin.run(FLAT, Pid(gains), o))
    assert got.pop("controller") == "pypid" and want.pop("controller") == "pid"
    # The identities name the controller too; the rest of them is the same
    # experiment.
    gi, wi = got.pop("identity"), want.pop("identity")
    assert gi.pop("controller") == "pypid" and wi.pop("controller") == "pid"
    assert gi == wi
    close(got, want, 1e-9)
