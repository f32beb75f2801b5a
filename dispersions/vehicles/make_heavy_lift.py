#!/usr/bin/env python3
"""Writes the heavy-lift reference vehicle: a fictitious five-engine first stage with
a two-stage upper stack (Saturn-V-like proportions, not any real vehicle's data), at
liftoff, max-q and pre-staging.

For each mass state it writes a lumped-mass beam (beams/heavy-lift-<cond>.toml: the base
body = structure plus non-sloshing propellant) and a vehicle file
(heavy-lift-<cond>.toml) that references the beam, so `flexmc` solves the free-free
modes when it loads the vehicle. The base-body mass, CM and inertia written into the
vehicle are the beam's own lumped totals (a test checks they agree), the rate-gyro
blend weights null the slopes of the first two pitch bending modes at the gyros, and
the autopilot gains follow from the rigid-body parameters. Standard library only;
needs a built `flexmc` binary (for the gyro blend) at ../../target/release/flexmc.

Run from this directory:  python3 make_heavy_lift.py
"""
import math
import os
import subprocess
import sys
import tempfile
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
FLEXMC = os.path.join(HERE, "..", "..", "target", "release", "flexmc")
N_MODES = 71
# The ascent's states (write_ascent) lump slosh masses continuously and put each tank's
# gridpoint at the slosh mass (shapes carried rigidly from the nearest station), so that
# nothing jumps between states; the three frozen slices keep the nearest-station
# lumping they were written with.
CONTINUOUS = False
# The ascent keeps the lowest modes of each kind (a count cut would swap modes at its
# edge between mass states); None: the N_MODES lowest.
PER_KIND = None
# Where vehicle_text writes beams (None: HERE).
OUT_DIR = None

# The ascent (write_ascent): liftoff to pre-staging with the propellant burnt at a
# constant mass flow, thrust rising as the back pressure falls, and a gravity turn.
ASCENT = "heavy-lift-ascent"
ASCENT_TIMES = [0, 20, 40, 60, 80, 100, 110, 120, 130, 140, 150, 160]
ASCENT_END_S = 160
T_VAC = 7.78e6  # per engine, N
ISP_VAC = 304.0  # s
A_EXIT = 10.0  # per engine, m²
MDOT = 5 * T_VAC / (ISP_VAC * 9.80665)  # kg/s, all five engines
RE = 6.371e6
KICK_S, KICK_DEG = 20.0, 0.3  # pitch-over at 20 s; gravity turn after (max q at 81 s)
S_REF = 78.54
CD = [(0.0, 0.30), (0.8, 0.32), (1.05, 0.55), (1.3, 0.50), (2.0, 0.38), (3.0, 0.30), (5.0, 0.25), (10.0, 0.22)]
CN_ALPHA = [(0.0, 2.6), (0.8, 2.8), (1.1, 3.4), (1.5, 3.1), (2.5, 2.6), (4.0, 2.2), (8.0, 2.0)]
CP_X = [(0.0, 72.0), (0.9, 70.0), (1.2, 66.0), (2.0, 64.0), (4.0, 63.0), (8.0, 63.0)]
DAMPING = 0.005
RADIUS = 5.0  # vehicle radius, m
ENGINE_R = 4.5  # outboard engine radius, m
CANT_DEG = 2.0  # outboard engines canted towards the axis
LENGTH = 110.0
DX = 2.5
G0 = 9.80665

# Tanks: (name, x_bottom, x_top, full liquid mass kg, free-surface radius m)
TANKS = [
    ("rp1", 6.0, 22.0, 650e3, 5.0),
    ("lox1", 26.0, 42.0, 1500e3, 4.6),
    ("lox2", 48.0, 56.0, 370e3, 3.8),
    ("lh2", 56.0, 70.0, 80e3, 4.4),
]
# Baffled tanks: slosh damping ratio (ASSUMED; unbaffled tanks are nearer 0.005).
SLOSH_DAMPING = 0.02

# Mass states: liquid left per tank, sloshing fraction per tank, thrust per engine,
# flight condition.
STATES = {
    "liftoff": dict(
        title="liftoff (t = 0 s)",
        liquid=[650e3, 1500e3, 370e3, 80e3],
        slosh_frac=[0.09, 0.09, 0.10, 0.10],
        thrust=6.77e6,
        cond=dict(name="liftoff", velocity_m_s=1.0, dynamic_pressure_pa=0.0, axial_force_other_n=0.0),
        # No dynamic pressure at liftoff, so the coefficients are inert; they are kept so
        # that aero dispersions resolve to the same parameters at every condition.
        aero=dict(cn_alpha=2.5, ref_area_m2=78.54, cp_m=[70.0, 0.0, 0.0]),
    ),
    "maxq": dict(
        title="max-q (t = 80 s)",
        liquid=[320e3, 730e3, 370e3, 80e3],
        slosh_frac=[0.22, 0.22, 0.10, 0.10],
        thrust=7.30e6,
        cond=dict(name="max-q", velocity_m_s=500.0, dynamic_pressure_pa=35.0e3, axial_force_other_n=-1.4e6),
        aero=dict(cn_alpha=2.5, ref_area_m2=78.54, cp_m=[70.0, 0.0, 0.0]),
    ),
    "prestaging": dict(
        title="pre-staging (t = 150 s)",
        liquid=[30e3, 70e3, 370e3, 80e3],
        slosh_frac=[0.40, 0.40, 0.10, 0.10],
        thrust=7.70e6,
        cond=dict(name="pre-staging", velocity_m_s=2300.0, dynamic_pressure_pa=3.0e3, axial_force_other_n=-0.2e6),
        aero=dict(cn_alpha=2.0, ref_area_m2=78.54, cp_m=[65.0, 0.0, 0.0]),
    ),
}

ENGINE_MASS = 8400.0
ENGINE_CG = -2.0  # engine CG aft of its gimbal, m
ENGINE_I = (1.0e4, 3.0e4, 3.0e4)
ENGINES = [  # name, (y, z) of the gimbal
    ("e_center", 0.0, 0.0),
    ("e_py", ENGINE_R, 0.0),
    ("e_my", -ENGINE_R, 0.0),
    ("e_pz", 0.0, ENGINE_R),
    ("e_mz", 0.0, -ENGINE_R),
]
GYRO_X = [40.0, 60.0, 85.0]
INS_X = 85.0
SERVO_HZ = 6.0
LOOP_DELAY_S = 0.02
ACT_DELAY_S = 0.01
ACT_LAG_S = 0.005

xs = [round(i * DX, 6) for i in range(int(LENGTH / DX) + 1)]


def sname(x):
    return f"x{int(round(x * 10)):04d}"


def spread(masses, a, b, m):
    """Adds mass m uniformly on [a, b] to the stations (linear hat functions)."""
    n = 200
    for k in range(n):
        x = a + (b - a) * (k + 0.5) / n
        i = min(int(x // DX), len(xs) - 2)
        f = (x - xs[i]) / DX
        masses[i] += m / n * (1 - f)
        masses[i + 1] += m / n * f


def stations(state):
    m = [0.0] * len(xs)
    spread(m, 0.0, 5.0, 60e3)  # thrust structure
    spread(m, 5.0, 42.0, 70e3)  # first-stage tanks and skirts
    spread(m, 42.0, 70.0, 40e3)  # interstage, second stage dry
    spread(m, 70.0, LENGTH, 150e3)  # third stage, payload, fairing
    slosh = []
    for (name, a, b, full, rad), left, frac in zip(TANKS, state["liquid"], state["slosh_frac"]):
        h = (b - a) * left / full
        ms = frac * left
        spread(m, a, a + h, left - ms)
        slosh.append((name, a + h * 0.85, ms, h, rad))
    return m, slosh


def beam_text(m, slosh, name):
    """The whole vehicle with hinges and slosh masses locked (the paper's modes, eq. 27:
    mass-normalized over base, effectors and slosh masses): the base lumps, the slosh
    masses on their tank stations, and the engine cluster as a station at the engines'
    CG joined rigidly (stiffness x100) to the gimbal station. Lateral engine offsets
    enter as rotary inertia (m z² in pitch, m y² in yaw, m r² in roll)."""
    out = [f'name = "{name}"', ""]
    ei, gj, ea = 4.1e11, 3.2e11, 3.3e10
    eng_ixx = sum(ENGINE_I[0] + ENGINE_MASS * (y * y + z * z) for _, y, z in ENGINES)
    eng_iyy = sum(ENGINE_I[1] + ENGINE_MASS * z * z for _, y, z in ENGINES)
    eng_izz = sum(ENGINE_I[2] + ENGINE_MASS * y * y for _, y, z in ENGINES)
    out += ["[[stations]]", 'name = "engines"', f"x_m = {ENGINE_CG!r}",
            f"mass_kg = {5 * ENGINE_MASS!r}", f"inertia_kg_m2 = [{eng_ixx!r}, {eng_iyy!r}, {eng_izz!r}]",
            f"ei_n_m2 = [{100 * ei!r}, {100 * ei!r}]", f"gj_n_m2 = {100 * gj!r}", f"ea_n = {100 * ea!r}", ""]
    extra = [0.0] * len(xs)
    for _, sx, ms_, _, _ in slosh:
        if CONTINUOUS:
            # Linear hat functions: the lumps move smoothly as the level falls.
            i = min(int(sx // DX), len(xs) - 2)
            f = (sx - xs[i]) / DX
            extra[i] += ms_ * (1 - f)
            extra[i + 1] += ms_ * f
        else:
            extra[xs.index(min(xs, key=lambda x: abs(x - sx)))] += ms_
    for i, x in enumerate(xs):
        ixx, iyy = station_inertia(m[i])
        out.append("[[stations]]")
        out.append(f'name = "{sname(x)}"')
        out.append(f"x_m = {x!r}")
        out.append(f"mass_kg = {m[i] + extra[i]!r}")
        out.append(f"inertia_kg_m2 = [{ixx!r}, {iyy!r}, {iyy!r}]")
        if i + 1 < len(xs):
            out.append(f"ei_n_m2 = [{ei!r}, {ei!r}]")
            out.append(f"gj_n_m2 = {gj!r}")
            out.append(f"ea_n = {ea!r}")
        out.append("")
    return "\n".join(out)


def station_inertia(mi):
    """Rotary inertia of a station's base-body lump (half a solid cylinder slice)."""
    return mi * RADIUS**2 / 2 * 0.5, mi * (RADIUS**2 / 4 + DX**2 / 12) * 0.5


def base_props(m):
    ms = sum(m)
    cm = sum(mi * x for mi, x in zip(m, xs)) / ms
    ixx = sum(station_inertia(mi)[0] for mi in m)
    iyy = sum(station_inertia(mi)[1] + mi * (x - cm) ** 2 for mi, x in zip(m, xs))
    return ms, cm, ixx, iyy


def slosh_hz(accel, h, radius):
    """First lateral slosh mode of a cylindrical tank: ω² = (1.841 a / R) tanh(1.841 h / R)."""
    k = 1.841 / radius
    return math.sqrt(k * accel * math.tanh(k * max(h, 0.2))) / (2 * math.pi)


def blend(beam_path):
    """Weights of the three gyros: sum 1, zero slope of the first two pitch bending modes."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "modes.toml")
        subprocess.run([FLEXMC, "beam", beam_path, "--modes", str(N_MODES), "--out", out], check=True,
                       capture_output=True)
        t = tomllib.load(open(out, "rb"))
    names = [md["name"] for md in t["modes"]]
    cols = [names.index("bend_pitch1"), names.index("bend_pitch2")]
    gp = {g["name"]: g for g in t["gridpoints"]}
    rows = [[1.0, 1.0, 1.0]]
    for c in cols:
        rows.append([gp[sname(x)]["psi"][1][c] for x in GYRO_X])
    # Solve the 3x3 system by Cramer's rule.
    def det(a):
        return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
    dd = det(rows)
    w = []
    for j in range(3):
        a = [r[:] for r in rows]
        for i, bi in enumerate([1.0, 0.0, 0.0]):
            a[i][j] = bi
        w.append(det(a) / dd)
    freqs = {md["name"]: md["freq_hz"] for md in t["modes"]}
    return w, freqs


def autopilot(st):
    """Rigid-body parameters about the integrated CM (base, engines, slosh masses) and
    the PD gains they give: (m_T, x_cm, J_T, a_B, mu_c, mu_alpha, kp, kd, kp_roll,
    kd_roll, w_c, w_r)."""
    m, slosh = stations(st)
    ms, cm, ixx, iyy = base_props(m)
    m_tot = ms + 5 * ENGINE_MASS + sum(s[2] for s in slosh)
    x_cm = (ms * cm + 5 * ENGINE_MASS * ENGINE_CG + sum(s[2] * s[1] for s in slosh)) / m_tot
    i_t = iyy + ms * (cm - x_cm) ** 2 + 5 * ENGINE_MASS * (ENGINE_CG - x_cm) ** 2 + sum(
        s[2] * (s[1] - x_cm) ** 2 for s in slosh)
    thrust_total = 5 * st["thrust"]
    accel = (thrust_total + st["cond"]["axial_force_other_n"]) / m_tot
    mu_c = thrust_total * x_cm / i_t
    # Rigid pitch/yaw PD: crossover w_c, zero at w_c/3; roll PD likewise.
    w_c = 0.9
    kd = w_c / mu_c
    # Aero: mu_alpha = N_alpha l_alpha / J_T; K_p at least twice mu_alpha / mu_c (6 dB).
    mu_a = 0.0
    if st["aero"]:
        ae = st["aero"]
        mu_a = st["cond"]["dynamic_pressure_pa"] * ae["ref_area_m2"] * ae["cn_alpha"] * (ae["cp_m"][0] - x_cm) / i_t
    kp = max(kd * w_c / 3.0, 2.0 * mu_a / mu_c)
    j_roll = ixx + 5 * ENGINE_I[0] + 4 * ENGINE_MASS * ENGINE_R**2
    mu_r = 4 * st["thrust"] * ENGINE_R / j_roll
    w_r = 1.5
    kd_r = w_r / mu_r
    kp_r = kd_r * w_r / 3.0
    return m_tot, x_cm, i_t, accel, mu_c, mu_a, kp, kd, kp_r, kd_r, w_c, w_r


def vehicle_text(key, st):
    m, slosh = stations(st)
    ms, cm, ixx, iyy = base_props(m)
    beam_rel = f"beams/heavy-lift-{key}.toml"
    with open(os.path.join(OUT_DIR or HERE, beam_rel), "w") as f:
        f.write(f"# Generated by make_heavy_lift.py: heavy-lift base body at {st['title']}.\n")
        f.write(beam_text(m, slosh, f"heavy-lift-{key}"))
    w, freqs = blend(os.path.join(OUT_DIR or HERE, beam_rel))
    m_tot, x_cm, i_t, accel, mu_c, mu_a, kp, kd, kp_r, kd_r, w_c, w_r = autopilot(st)
    b1 = freqs["bend_pitch1"]
    L = []
    a = L.append
    a(f"# Generated by make_heavy_lift.py — edit the script, not this file.")
    a(f"# Heavy-lift reference vehicle at {st['title']}: a FICTITIOUS five-engine first stage")
    a(f"# with a two-stage upper stack (Saturn-V-like proportions; not any real vehicle's data).")
    a(f"# Structural frame: x forward from the gimbal plane (station 0), y right, z down.")
    a(f"# Base body = structure + non-sloshing propellant, lumped on the beam {beam_rel}")
    a(f"# ({len(xs)} stations, EI 4.1e11 N m², GJ 3.2e11 N m², EA 3.3e10 N); its {N_MODES} lowest")
    a(f"# free-free modes (first pitch bending {b1:.3f} Hz) are solved when the file loads.")
    a(f"# Rigid parameters: m_T = {m_tot:.6g} kg, CM at x = {x_cm:.4f} m, J_T = {i_t:.5g} kg m²,")
    a(f"# thrust acceleration {accel:.4g} m/s², mu_c = T l_c / J_T = {mu_c:.4g} s^-2,")
    a(f"# mu_alpha = N_alpha l_alpha / J_T = {mu_a:.4g} s^-2 (from the file's aero).")
    a("")
    a(f'name = "heavy-lift-{key}"')
    a(f'description = "Heavy-lift reference vehicle (fictitious), {st["title"]}"')
    a("")
    a("[beam]")
    a(f'file = "{beam_rel}"')
    if PER_KIND:
        a("modes_per_kind = { " + ", ".join(f"{k} = {v}" for k, v in PER_KIND.items()) + " }")
    else:
        a(f"modes = {N_MODES}")
    a(f"damping = {DAMPING}")
    a("")
    a("[base]")
    a(f"mass_kg = {ms!r}")
    a(f"cm_m = [{cm!r}, 0.0, 0.0]")
    a(f"inertia_kg_m2 = [[{ixx!r}, 0.0, 0.0], [0.0, {iyy!r}, 0.0], [0.0, 0.0, {iyy!r}]]")
    a("")
    a("# Gimbal points hang on the aft station (outboard ones carried rigidly to their radius).")
    for name, y, z in ENGINES:
        a("[[gridpoints]]")
        a(f'name = "g_{name}"')
        a(f'station = "{sname(0.0)}"')
        a(f"position_m = [0.0, {y!r}, {z!r}]")
        a("")
    for name, xa, xb, *_ in TANKS:
        sx = [s for s in slosh if s[0] == name][0][1]
        near = min(xs, key=lambda x: abs(x - sx))
        if CONTINUOUS:
            # The nearest station, carried rigidly to the slosh mass (the station name
            # is resolved at load, so a change of station is no change of the file's
            # structure; the position moves smoothly).
            station, pos = near, sx
        else:
            station, pos = near, near
        a("[[gridpoints]]")
        a(f'name = "tank_{name}"')
        a(f'station = "{sname(station)}"')
        a(f"position_m = [{pos!r}, 0.0, 0.0]")
        a("")
    for k, x in enumerate(GYRO_X):
        a("[[gridpoints]]")
        a(f'name = "gyro{k + 1}"')
        a(f'station = "{sname(x)}"')
        a(f"position_m = [{x!r}, 0.0, 0.0]")
        a("")
    a("[[gridpoints]]")
    a('name = "iu"')
    a(f'station = "{sname(INS_X)}"')
    a(f"position_m = [{INS_X!r}, 0.0, 0.0]")
    a("")
    c = math.cos(math.radians(CANT_DEG))
    s = math.sin(math.radians(CANT_DEG))
    for name, y, z in ENGINES:
        r = math.hypot(y, z)
        d = [1.0, 0.0, 0.0] if r == 0 else [c, -s * y / r, -s * z / r]
        a("[[effectors]]")
        a(f'name = "{name}"')
        a('type = "nozzle"')
        a(f'gridpoint = "g_{name}"')
        a("hinge_axes = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]")
        a('hinge_names = ["pitch", "yaw"]')
        a(f"mass_kg = {ENGINE_MASS!r}")
        a(f"cm_offset_m = [{ENGINE_CG!r}, 0.0, 0.0]")
        a(f"inertia_kg_m2 = [[{ENGINE_I[0]!r}, 0.0, 0.0], [0.0, {ENGINE_I[1]!r}, 0.0], [0.0, 0.0, {ENGINE_I[2]!r}]]")
        a("hinge_stiffness_n_m_rad = [0.0, 0.0]")
        a("hinge_damping_n_m_s_rad = [0.0, 0.0]")
        a(f"thrust_n = {st['thrust']!r}")
        a(f"thrust_dir = [{d[0]!r}, {d[1]!r}, {d[2]!r}]")
        a("")
    for name, sx, ms_, h, rad in slosh:
        near = sx if CONTINUOUS else min(xs, key=lambda x: abs(x - sx))
        a("[[slosh]]")
        a(f'name = "{name}"')
        a(f'gridpoints = ["tank_{name}"]')
        a(f"position_m = [{near!r}, 0.0, 0.0]")
        a(f"mass_kg = {ms_!r}")
        a(f"freq_hz = {slosh_hz(accel, h, rad)!r}")
        a(f"damping = {SLOSH_DAMPING}")
        a("")
    for k in range(3):
        a("[[sensors]]")
        a(f'name = "rg{k + 1}"')
        a('type = "rate_gyro"')
        a(f'gridpoint = "gyro{k + 1}"')
        a("")
    a("[[sensors]]")
    a('name = "ins"')
    a('type = "attitude"')
    a('gridpoint = "iu"')
    a("")
    a("[[sensors]]")
    a('name = "acc"')
    a('type = "accelerometer"')
    a('gridpoint = "iu"')
    a("")
    a("[[conditions]]")
    for k2, v in st["cond"].items():
        a(f"{k2} = {v!r}" if not isinstance(v, str) else f'{k2} = "{v}"')
    if st["aero"]:
        a("")
        a("[conditions.aero]")
        for k2, v in st["aero"].items():
            a(f"{k2} = {v!r}")
    a("")
    a(f"# Autopilot: PD per axis on the INS attitude and the blend of three rate gyros")
    a(f"# (weights sum to 1 and null the first two pitch bending slopes at the gyros);")
    a(f"# rigid crossover {w_c} rad/s pitch/yaw, {w_r} rad/s roll; a second-order low-pass")
    a(f"# on each axis command gain-stabilizes the bending modes, and on pitch and yaw two")
    a(f"# wide notches at the first bending frequency and 12 % above it keep that mode")
    a(f"# gain-stabilized under the study's dispersions (with the low-pass alone its peak")
    a(f"# reached +15 dB and 14 % of the dispersed samples were closed-loop unstable:")
    a(f"# low modal damping and mis-blended gyro slopes); {LOOP_DELAY_S * 1e3:.0f} ms loop")
    a(f"# delay. Servos {SERVO_HZ} Hz, zeta 0.7, {ACT_LAG_S * 1e3:.0f} ms lag, {ACT_DELAY_S * 1e3:.0f} ms delay.")
    a("[control]")
    a("pade_order = 4")
    a("")
    rate = ", ".join(f'{{ sensor = "rg{k + 1}", weight = {w[k]!r} }}' for k in range(3))
    for axis, kp_, kd_, lp in [("pitch", kp, kd, 1.2 * b1 / 2), ("yaw", kp, kd, 1.2 * b1 / 2),
                               ("roll", kp_r, kd_r, 1.0)]:
        a("[[control.loops]]")
        a(f'axis = "{axis}"')
        a('attitude = [{ sensor = "ins" }]')
        a(f"rate = [{rate}]")
        a(f"kp = {kp_!r}")
        a(f"kd = {kd_!r}")
        a(f"delay_s = {LOOP_DELAY_S}")
        filters = [f'{{ type = "lowpass2", freq_hz = {lp!r}, damping = 0.6 }}']
        if axis != "roll":
            filters += [f'{{ type = "notch", freq_hz = {b1!r}, damping_num = 0.03, damping_den = 0.5 }}',
                        f'{{ type = "notch", freq_hz = {1.12 * b1!r}, damping_num = 0.05, damping_den = 0.5 }}']
        a(f"command_filter = [{', '.join(filters)}]")
        a("")
    a("# Allocation: every engine's pitch (yaw) hinge takes the pitch (yaw) command; the")
    a("# four outboard engines deflect differentially for roll (a positive deflection about")
    a("# +y or +z makes a negative moment about that axis behind the CM).")
    for name, y, z in ENGINES:
        for hinge in ["pitch", "yaw"]:
            mix = {hinge: -1.0}
            if hinge == "pitch" and y != 0.0:
                mix["roll"] = -0.25 * math.copysign(1.0, y)
            if hinge == "yaw" and z != 0.0:
                mix["roll"] = -0.25 * math.copysign(1.0, z)
            a("[[control.actuators]]")
            a(f'effector = "{name}"')
            a(f'hinge = "{hinge}"')
            a(f"bandwidth_hz = {SERVO_HZ}")
            a("damping_ratio = 0.7")
            # Fictitious servo limits of the class: 8 deg, 15 deg/s.
            a(f"position_limit_rad = {math.radians(8.0)!r}")
            a(f"rate_limit_rad_s = {math.radians(15.0)!r}")
            a(f"lag_s = {ACT_LAG_S}")
            a(f"delay_s = {ACT_DELAY_S}")
            a("mix = { " + ", ".join(f"{k2} = {v!r}" for k2, v in mix.items()) + " }")
            a("")
    return "\n".join(L)


def table(tab, x):
    """Linear interpolation in a [(x, y)] table, constant beyond its ends."""
    if x <= tab[0][0]:
        return tab[0][1]
    for (x0, y0), (x1, y1) in zip(tab, tab[1:]):
        if x <= x1:
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return tab[-1][1]


def atmosphere(h):
    """U.S. Standard Atmosphere 1976 below 86 km: (pressure Pa, density kg/m³, speed
    of sound m/s) at geopotential height h (m)."""
    layers = [(0.0, -6.5e-3), (11e3, 0.0), (20e3, 1.0e-3), (32e3, 2.8e-3), (47e3, 0.0),
              (51e3, -2.8e-3), (71e3, -2.0e-3), (86e3, 0.0)]
    gmr = 0.0341632  # g0 M / R, K/m
    t, p = 288.15, 101325.0
    h = max(h, 0.0)
    for (hb, lapse), (hn, _) in zip(layers, layers[1:]):
        top = min(h, hn)
        if lapse == 0.0:
            p *= math.exp(-gmr * (top - hb) / t)
        else:
            p *= (t / (t + lapse * (top - hb))) ** (gmr / lapse)
            t += lapse * (top - hb)
        if h <= hn:
            break
    return p, p / (287.053 * t), math.sqrt(1.4 * 287.053 * t)


def m_liftoff():
    m, slosh = stations(STATES["liftoff"])
    return sum(m) + 5 * ENGINE_MASS + sum(s[2] for s in slosh)


def trajectory():
    """Planar gravity turn over a spherical non-rotating Earth: vertical rise, a
    pitch-over of KICK_DEG at KICK_S, then zero angle of attack (thrust along the
    velocity). RK4 at 10 ms; rows every second: t, speed, dynamic pressure, Mach,
    drag, altitude, axial acceleration."""
    m0 = m_liftoff()

    def rhs(t, y):
        v, gam, h = y
        p, rho, a = atmosphere(h)
        thrust = 5 * (T_VAC - p * A_EXIT)
        mach = v / a
        drag = 0.5 * rho * v * v * S_REF * table(CD, mach)
        m = m0 - MDOT * t
        g = G0 * (RE / (RE + h)) ** 2
        dv = (thrust - drag) / m - g * math.sin(gam)
        dgam = 0.0 if t < KICK_S else -(g / v - v / (RE + h)) * math.cos(gam)
        return [dv, dgam, v * math.sin(gam)]

    y, t, dt = [0.0, math.pi / 2, 0.0], 0.0, 0.01
    rows = []
    for k in range(int(ASCENT_END_S / dt) + 1):
        t = k * dt
        if k % 100 == 0:
            v, gam, h = y
            p, rho, a = atmosphere(h)
            drag = 0.5 * rho * v * v * S_REF * table(CD, v / a)
            thrust = 5 * (T_VAC - p * A_EXIT)
            rows.append(dict(t=round(t), v=v, q=0.5 * rho * v * v, mach=v / a, drag=drag, h=h,
                             thrust=thrust / 5, accel=(thrust - drag) / (m0 - MDOT * t)))
        if abs(t - KICK_S) < dt / 2:
            y[1] -= math.radians(KICK_DEG)
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, [a + dt / 2 * b for a, b in zip(y, k1)])
        k3 = rhs(t + dt / 2, [a + dt / 2 * b for a, b in zip(y, k2)])
        k4 = rhs(t + dt, [a + dt * b for a, b in zip(y, k3)])
        y = [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
    return rows


def slosh_fraction(h, radius):
    """First-mode slosh mass over liquid mass in a flat-bottomed cylinder (the
    equivalent mechanical model): (2R / (ξ(ξ²−1) h)) tanh(ξ h / R), ξ = 1.841."""
    xi = 1.841
    h = max(h, 0.05)
    return 2 * radius / (xi * (xi * xi - 1) * h) * math.tanh(xi * h / radius)


def row_condition(r, name):
    """The flight condition and aero of a trajectory row (speed at least 1 m/s)."""
    return (dict(name=name, velocity_m_s=max(r["v"], 1.0), dynamic_pressure_pa=r["q"],
                 axial_force_other_n=-r["drag"]),
            dict(cn_alpha=table(CN_ALPHA, r["mach"]), ref_area_m2=S_REF,
                 cp_m=[table(CP_X, r["mach"]), 0.0, 0.0]))


# (altitude m, wind m/s) of the synthetic design wind: still air to 5.5 km (a run from
# 60 s, 5.2 km, starts undisturbed), building to 20 m/s at 9.5 km, a shear to a 40 m/s
# peak at 11 km (where max q falls, 81 s), decaying above.
WIND_PROFILE = [(0.0, 0.0), (5500.0, 0.0), (8000.0, 15.0), (9500.0, 20.0), (11000.0, 40.0),
                (12500.0, 25.0), (14000.0, 10.0), (20000.0, 3.0), (60000.0, 0.0)]


def write_ascent():
    """heavy-lift-ascent/: the mass states, their beams, the trajectory table and the
    flight file."""
    global CONTINUOUS, PER_KIND, OUT_DIR
    out = os.path.join(HERE, ASCENT)
    os.makedirs(os.path.join(out, "beams"), exist_ok=True)
    CONTINUOUS, OUT_DIR = True, out
    PER_KIND = dict(axial=3, bend_yaw=6, bend_pitch=6, torsion=3)
    rows = trajectory()
    fr = TANKS[0][3] / (TANKS[0][3] + TANKS[1][3])
    with open(os.path.join(out, "trajectory.csv"), "w") as f:
        f.write("t_s,velocity_m_s,dynamic_pressure_pa,axial_force_other_n,mach,altitude_m\n")
        for r in rows:
            c, a = row_condition(r, "")
            f.write(f"{float(r['t'])!r},{c['velocity_m_s']!r},{c['dynamic_pressure_pa']!r},"
                    f"{c['axial_force_other_n']!r},{r['mach']!r},{r['h']!r}\n")
    # The synthetic design wind (its component normal to the vehicle axis in the pitch
    # plane) against altitude.
    with open(os.path.join(out, "wind.csv"), "w") as f:
        f.write("altitude_m,wind_z_m_s\n")
        for h, w in WIND_PROFILE:
            f.write(f"{h!r},{w!r}\n")
    # The aero coefficients against Mach on the union of both tables' breakpoints (the
    # same piecewise-linear functions).
    with open(os.path.join(out, "aero.csv"), "w") as f:
        f.write("mach,cn_alpha,cp_x_m\n")
        for m in sorted({x for x, _ in CN_ALPHA} | {x for x, _ in CP_X}):
            f.write(f"{m!r},{table(CN_ALPHA, m)!r},{table(CP_X, m)!r}\n")
    flight = [f"# Generated by make_heavy_lift.py — edit the script, not this file.",
              f"# The heavy-lift vehicle from liftoff to pre-staging: mass states (propellant at",
              f"# {MDOT:.0f} kg/s, slosh mass, frequency and position by fill level, beam modes",
              f"# re-solved per state), the gravity-turn trajectory (trajectory.csv) and the",
              f"# autopilot: per-state filters, and the PD gains scheduled every second (schedule.csv).",
              f'name = "{ASCENT}"', "", "[trajectory]", 'file = "trajectory.csv"', "",
              "# Normal-force slope and centre of pressure against Mach.",
              "[aero_table]", 'file = "aero.csv"', "",
              "# PD gains at every second (the states' design at each trajectory row).",
              "[schedule]", 'file = "schedule.csv"', ""]
    def ascent_state(t):
        r = rows[t]
        consumed = MDOT * t
        liquid = [TANKS[0][3] - fr * consumed, TANKS[1][3] - (1 - fr) * consumed, TANKS[2][3], TANKS[3][3]]
        frac = [min(slosh_fraction((b - a) * left / full, rad), 0.9)
                for (_, a, b, full, rad), left in zip(TANKS, liquid)]
        cond, aero = row_condition(r, f"t{t}")
        return dict(title=f"t = {t} s (h = {r['h'] / 1e3:.1f} km, Mach {r['mach']:.2f}, q = {r['q'] / 1e3:.1f} kPa)",
                    liquid=liquid, slosh_frac=frac, thrust=r["thrust"], cond=cond, aero=aero)

    # The gain schedule: the states' PD design at every second of the trajectory (the
    # aero gain follows q, which is far from linear between states).
    cols = [f"control.loops[{ax}].{g}" for ax in ("pitch", "yaw") for g in ("kp", "kd")]
    with open(os.path.join(out, "schedule.csv"), "w") as f:
        f.write(",".join(["t_s"] + cols) + "\n")
        for t in range(ASCENT_END_S + 1):
            g = autopilot(ascent_state(t))
            f.write(",".join([repr(float(t))] + [repr(x) for x in (g[6], g[7], g[6], g[7])]) + "\n")
    for t in ASCENT_TIMES:
        st = ascent_state(t)
        key = f"t{t:03d}"
        text = vehicle_text(key, st).replace(f'"heavy-lift-{key}"', f'"{ASCENT}-{key}"')
        with open(os.path.join(out, f"{key}.toml"), "w") as f:
            f.write(text)
        flight += ["[[mass_states]]", f"t_s = {float(t)!r}", f'vehicle = "{key}.toml"', ""]
    with open(os.path.join(out, "flight.toml"), "w") as f:
        f.write("\n".join(flight))
    qmax = max(rows, key=lambda r: r["q"])
    print(f"wrote {ASCENT}/ ({len(ASCENT_TIMES)} mass states; max q {qmax['q'] / 1e3:.1f} kPa at {qmax['t']} s, "
          f"Mach {qmax['mach']:.2f}; {rows[-1]['h'] / 1e3:.1f} km, {rows[-1]['v']:.0f} m/s at {ASCENT_END_S} s)")
    CONTINUOUS, PER_KIND, OUT_DIR = False, None, None


def main():
    if not os.path.exists(FLEXMC):
        sys.exit(f"build flexmc first (cargo build --release): {FLEXMC} not found")
    os.makedirs(os.path.join(HERE, "beams"), exist_ok=True)
    for key, st in STATES.items():
        text = vehicle_text(key, st)
        with open(os.path.join(HERE, f"heavy-lift-{key}.toml"), "w") as f:
            f.write(text)
        print(f"wrote heavy-lift-{key}.toml")
    write_ascent()


if __name__ == "__main__":
    main()
