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
# The ascent's states (write_ascent) lump slosh masses continuously and hang each tank's
# gridpoint on a fixed station, so that nothing jumps between states; the three frozen
# slices keep the nearest-station lumping they were written with.
CONTINUOUS = False
# The ascent keeps the lowest modes of each kind (a count cut would swap modes at its
# edge between mass states); None: the N_MODES lowest.
PER_KIND = None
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


def vehicle_text(key, st):
    m, slosh = stations(st)
    ms, cm, ixx, iyy = base_props(m)
    beam_rel = f"beams/heavy-lift-{key}.toml"
    with open(os.path.join(HERE, beam_rel), "w") as f:
        f.write(f"# Generated by make_heavy_lift.py: heavy-lift base body at {st['title']}.\n")
        f.write(beam_text(m, slosh, f"heavy-lift-{key}"))
    w, freqs = blend(os.path.join(HERE, beam_rel))
    # Rigid-body parameters about the integrated CM (base, engines, slosh masses).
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
            # Fixed station at the tank's mid-height, carried rigidly to the slosh mass.
            station, pos = min(xs, key=lambda x: abs(x - (xa + xb) / 2)), sx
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
            a(f"lag_s = {ACT_LAG_S}")
            a(f"delay_s = {ACT_DELAY_S}")
            a("mix = { " + ", ".join(f"{k2} = {v!r}" for k2, v in mix.items()) + " }")
            a("")
    return "\n".join(L)


def main():
    if not os.path.exists(FLEXMC):
        sys.exit(f"build flexmc first (cargo build --release): {FLEXMC} not found")
    os.makedirs(os.path.join(HERE, "beams"), exist_ok=True)
    for key, st in STATES.items():
        text = vehicle_text(key, st)
        with open(os.path.join(HERE, f"heavy-lift-{key}.toml"), "w") as f:
            f.write(text)
        print(f"wrote heavy-lift-{key}.toml")


if __name__ == "__main__":
    main()
