//! Lumped-mass free-free beam finite-element model: bending in two planes, torsion and
//! axial motion along the structural x axis, producing mass-normalized elastic modes
//! with Φ (translation) and Ψ (rotation) rows at every station, so vehicles get
//! orthogonal, consistent mode shapes (paper Sec. II: rigid-body modes removed).
//!
//! Degrees of freedom per station: u (x), v (y), w (z), θx, θy, θz. Euler–Bernoulli
//! frame elements between consecutive stations; sign conventions of the body axes
//! (z down): θy = −dw/dx, θz = +dv/dx. Degrees of freedom without mass (rotations of
//! stations with no rotary inertia) are condensed statically, which is exact for a
//! lumped mass matrix.

use nalgebra::{DMatrix, DVector};

use crate::schema::InputError as VehicleError;

pub use crate::schema::beam::{BeamFile, Station};

/// One elastic mode of the beam.
#[derive(Debug, Clone)]
pub struct BeamMode {
    /// Mode name (axial, bend_yaw, bend_pitch, torsion, numbered).
    pub name: String,
    /// Natural frequency, Hz.
    pub freq_hz: f64,
    /// Translational shape at each station (3 × stations).
    pub phi: DMatrix<f64>,
    /// Rotational shape at each station (3 × stations).
    pub psi: DMatrix<f64>,
}

#[derive(Debug, Clone)]
/// The free-free modes of a beam.
pub struct BeamModes {
    /// Station names, in order.
    pub station_names: Vec<String>,
    /// Station positions, m.
    pub x_m: Vec<f64>,
    /// Station masses, kg.
    pub masses: Vec<f64>,
    /// Station rotary inertias (x, y, z), kg m².
    pub inertias: Vec<[f64; 3]>,
    /// The elastic modes kept, by frequency.
    pub modes: Vec<BeamMode>,
    /// Number of (near-)zero-frequency modes removed.
    pub rigid_removed: usize,
    /// Full mass and stiffness matrices (6 dofs per station), for checks.
    pub mass: DVector<f64>,
    /// The assembled stiffness matrix.
    pub stiffness: DMatrix<f64>,
    /// Mode shapes over all dofs (columns), mass-normalized.
    pub shapes: DMatrix<f64>,
}

fn err(path: &str, field: String, reason: String) -> VehicleError {
    VehicleError::Invalid(crate::schema::FieldError {
        path: path.to_string(),
        field,
        reason,
    })
}

/// Which elastic modes a beam keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// The lowest n, whatever their kind.
    Lowest(usize),
    /// The lowest of each kind: [axial, bend_yaw, bend_pitch, torsion]. A set that
    /// stays the same physical modes as the mass distribution changes along a flight
    /// (a count cut can swap modes at its edge from one mass state to the next).
    PerKind([usize; 4]),
}

/// Mode-kind names, in `Keep::PerKind` order.
pub const KINDS: [&str; 4] = ["axial", "bend_yaw", "bend_pitch", "torsion"];

/// Reads and solves a beam file.
pub fn load(path: &std::path::Path, n_modes: usize) -> Result<BeamModes, VehicleError> {
    load_keep(path, Keep::Lowest(n_modes))
}

/// Reads and solves a beam file, keeping the modes `keep` selects.
pub fn load_keep(path: &std::path::Path, keep: Keep) -> Result<BeamModes, VehicleError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Io {
        path: name.clone(),
        source,
    })?;
    let def: BeamFile = crate::schema::parse_toml_as(&text, &name)?;
    solve_keep(&def, keep, &name)
}

/// Element stiffness in local dofs [u, v, w, θx, θy, θz] at both ends (12 × 12).
fn element(l: f64, ei_y: f64, ei_z: f64, gj: f64, ea: f64) -> DMatrix<f64> {
    let mut k = DMatrix::zeros(12, 12);
    let add = |k: &mut DMatrix<f64>, dofs: &[usize], m: &[f64], n: usize| {
        for i in 0..n {
            for j in 0..n {
                k[(dofs[i], dofs[j])] += m[i * n + j];
            }
        }
    };
    let a = ea / l;
    add(&mut k, &[0, 6], &[a, -a, -a, a], 2);
    let t = gj / l;
    add(&mut k, &[3, 9], &[t, -t, -t, t], 2);
    // Bending with slope coordinate φ = dy/dx: EI/L³ [12 6L −12 6L; …].
    let bend = |ei: f64| -> Vec<f64> {
        let c = ei / (l * l * l);
        let (l1, l2) = (l, l * l);
        vec![
            12.0 * c,
            6.0 * l1 * c,
            -12.0 * c,
            6.0 * l1 * c,
            6.0 * l1 * c,
            4.0 * l2 * c,
            -6.0 * l1 * c,
            2.0 * l2 * c,
            -12.0 * c,
            -6.0 * l1 * c,
            12.0 * c,
            -6.0 * l1 * c,
            6.0 * l1 * c,
            2.0 * l2 * c,
            -6.0 * l1 * c,
            4.0 * l2 * c,
        ]
    };
    // x–y plane: v with θz = dv/dx.
    add(&mut k, &[1, 5, 7, 11], &bend(ei_z), 4);
    // x–z plane: w with θy = −dw/dx: flip the sign of the θy rows and columns.
    let mut b = bend(ei_y);
    for i in 0..4 {
        for j in 0..4 {
            let s = if (i % 2 == 1) ^ (j % 2 == 1) {
                -1.0
            } else {
                1.0
            };
            b[i * 4 + j] *= s;
        }
    }
    add(&mut k, &[2, 4, 8, 10], &b, 4);
    k
}

/// Assembles and solves the free-free eigenproblem; keeps the first `n_modes`
/// elastic modes.
pub fn solve(def: &BeamFile, n_modes: usize, path: &str) -> Result<BeamModes, VehicleError> {
    solve_keep(def, Keep::Lowest(n_modes), path)
}

/// Assembles and solves the free-free eigenproblem; keeps the elastic modes `keep`
/// selects, lowest first; each is named by its kind and its rank among all the
/// beam's modes of that kind.
pub fn solve_keep(def: &BeamFile, keep: Keep, path: &str) -> Result<BeamModes, VehicleError> {
    let n_modes = match keep {
        Keep::Lowest(n) => n,
        Keep::PerKind(k) => k.iter().sum(),
    };
    let s = &def.stations;
    let ns = s.len();
    check_stations(s, path)?;
    let (k, m) = assemble(s);
    let nd = 6 * ns;
    let (r, c, kred, recover) = condense(&k, &m, path)?;
    let (minv_sqrt, ev, vecs) = plane_modes(&r, &kred, &m);
    let nr = r.len();
    let mut order: Vec<usize> = (0..nr).collect();
    order.sort_by(|&x, &y| {
        ev[x]
            .partial_cmp(&ev[y])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let lam_max = ev.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    // Rigid-body modes: eigenvalues at round-off level.
    let rigid = order
        .iter()
        .take_while(|&&i| ev[i].abs() <= 1e-9 * lam_max)
        .count();
    if matches!(keep, Keep::Lowest(_)) && nr < rigid + n_modes {
        return Err(err(
            path,
            "stations".into(),
            format!(
                "the model has only {} elastic modes; asked for {n_modes}",
                nr - rigid
            ),
        ));
    }
    let names: Vec<String> = s
        .iter()
        .enumerate()
        .map(|(i, st)| st.name.clone().unwrap_or_else(|| format!("s{i}")))
        .collect();
    let mut shapes = DMatrix::zeros(nd, n_modes);
    let mut modes = Vec::new();
    let mut counts = [0usize; 4];
    let mut q = 0;
    for &idx in order.iter().skip(rigid) {
        if q == n_modes {
            break;
        }
        let full = full_shape(vecs.column(idx), &minv_sqrt, &r, &c, &recover, nd);
        let kind = motion_kind(&full, &m, ns);
        counts[kind] += 1;
        if let Keep::PerKind(want) = keep {
            if counts[kind] > want[kind] {
                continue;
            }
        }
        let label = ["axial", "bend_yaw", "bend_pitch", "torsion"][kind];
        let lam = ev[idx].max(0.0);
        let phi = DMatrix::from_fn(3, ns, |d, i| full[6 * i + d]);
        let psi = DMatrix::from_fn(3, ns, |d, i| full[6 * i + 3 + d]);
        shapes.set_column(q, &full);
        modes.push(BeamMode {
            name: format!("{label}{}", counts[kind]),
            freq_hz: lam.sqrt() / (2.0 * std::f64::consts::PI),
            phi,
            psi,
        });
        q += 1;
    }
    if q < n_modes {
        let Keep::PerKind(want) = keep else {
            unreachable!("the count was checked");
        };
        let short: Vec<String> = (0..4)
            .filter(|&k| counts[k] < want[k])
            .map(|k| format!("{} {} of {}", KINDS[k], counts[k], want[k]))
            .collect();
        return Err(err(
            path,
            "stations".into(),
            format!(
                "the model has too few elastic modes of a kind: {}",
                short.join(", ")
            ),
        ));
    }
    Ok(BeamModes {
        station_names: names,
        x_m: s.iter().map(|st| st.x_m).collect(),
        masses: s.iter().map(|st| st.mass_kg).collect(),
        inertias: s.iter().map(|st| st.inertia_kg_m2).collect(),
        modes,
        rigid_removed: rigid,
        mass: m,
        stiffness: k,
        shapes,
    })
}

/// Stations in strictly increasing x with positive masses, non-negative inertias, and
/// positive stiffnesses for every element to the next station.
fn check_stations(s: &[Station], path: &str) -> Result<(), VehicleError> {
    let ns = s.len();
    if ns < 2 {
        return Err(err(
            path,
            "stations".into(),
            "a beam needs at least two stations".into(),
        ));
    }
    for (i, st) in s.iter().enumerate() {
        let f = format!("stations[{i}]");
        if !st.x_m.is_finite() || (i > 0 && st.x_m <= s[i - 1].x_m) {
            return Err(err(
                path,
                format!("{f}.x_m"),
                "stations must have finite, strictly increasing x".into(),
            ));
        }
        if !(st.mass_kg.is_finite() && st.mass_kg > 0.0) {
            return Err(err(
                path,
                format!("{f}.mass_kg"),
                format!("must be positive, got {}", st.mass_kg),
            ));
        }
        if st.inertia_kg_m2.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(err(
                path,
                format!("{f}.inertia_kg_m2"),
                "must be finite and non-negative".into(),
            ));
        }
        if i + 1 < ns {
            let pos = |v: Option<f64>, key: &str| -> Result<f64, VehicleError> {
                match v {
                    Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                    Some(x) => Err(err(
                        path,
                        format!("{f}.{key}"),
                        format!("must be positive, got {x}"),
                    )),
                    None => Err(err(
                        path,
                        format!("{f}.{key}"),
                        "needed for the element to the next station".into(),
                    )),
                }
            };
            let ei = st.ei_n_m2.ok_or_else(|| {
                err(
                    path,
                    format!("{f}.ei_n_m2"),
                    "needed for the element to the next station".into(),
                )
            })?;
            pos(Some(ei[0]), "ei_n_m2[0]")?;
            pos(Some(ei[1]), "ei_n_m2[1]")?;
            pos(st.gj_n_m2, "gj_n_m2")?;
            pos(st.ea_n, "ea_n")?;
        }
    }
    Ok(())
}

/// The free-free stiffness matrix (6 dofs per station) and the lumped mass diagonal.
fn assemble(s: &[Station]) -> (DMatrix<f64>, DVector<f64>) {
    let ns = s.len();
    let nd = 6 * ns;
    let mut k = DMatrix::zeros(nd, nd);
    let mut m = DVector::zeros(nd);
    for i in 0..ns {
        let st = &s[i];
        for d in 0..3 {
            m[6 * i + d] = st.mass_kg;
            m[6 * i + 3 + d] = st.inertia_kg_m2[d];
        }
        if i + 1 < ns {
            let ei = st.ei_n_m2.expect("checked");
            let ke = element(
                s[i + 1].x_m - st.x_m,
                ei[0],
                ei[1],
                st.gj_n_m2.expect("checked"),
                st.ea_n.expect("checked"),
            );
            for a in 0..12 {
                for b in 0..12 {
                    let ga = 6 * i + a;
                    let gb = 6 * i + b;
                    k[(ga, gb)] += ke[(a, b)];
                }
            }
        }
    }
    (k, m)
}

/// Static condensation of the massless dofs, x_c = −K_cc⁻¹ K_cr x_r: the retained and
/// condensed dof lists, the reduced stiffness and the recovery matrix.
#[allow(clippy::type_complexity)]
fn condense(
    k: &DMatrix<f64>,
    m: &DVector<f64>,
    path: &str,
) -> Result<(Vec<usize>, Vec<usize>, DMatrix<f64>, DMatrix<f64>), VehicleError> {
    let nd = m.len();
    let mmax = m.max();
    let r: Vec<usize> = (0..nd).filter(|&i| m[i] > 1e-12 * mmax).collect();
    let c: Vec<usize> = (0..nd).filter(|&i| m[i] <= 1e-12 * mmax).collect();
    let sub = |rows: &[usize], cols: &[usize]| {
        DMatrix::from_fn(rows.len(), cols.len(), |i, j| k[(rows[i], cols[j])])
    };
    let krr = sub(&r, &r);
    let (kred, recover) = if c.is_empty() {
        (krr, DMatrix::zeros(0, r.len()))
    } else {
        let kcc = sub(&c, &c);
        let kcr = sub(&c, &r);
        let chol = kcc.cholesky().ok_or_else(|| {
            err(
                path,
                "stations".into(),
                "the massless rotations are not restrained (check stiffness)".into(),
            )
        })?;
        let rec = -chol.solve(&kcr);
        (&krr + sub(&r, &c) * &rec, rec)
    };
    Ok((r, c, kred, recover))
}

/// Eigenvalues and eigenvectors of M^{-1/2} K M^{-1/2}, each uncoupled motion solved
/// alone; with M^{-1/2} of the retained dofs.
fn plane_modes(
    r: &[usize],
    kred: &DMatrix<f64>,
    m: &DVector<f64>,
) -> (Vec<f64>, Vec<f64>, DMatrix<f64>) {
    // Symmetric standard form: M^{-1/2} K M^{-1/2}.
    let nr = r.len();
    let minv_sqrt: Vec<f64> = r.iter().map(|&i| 1.0 / m[i].sqrt()).collect();
    let a = DMatrix::from_fn(nr, nr, |i, j| kred[(i, j)] * minv_sqrt[i] * minv_sqrt[j]);
    let a = (&a + a.transpose()) * 0.5;
    // The four motions (axial u; torsion θx; yaw plane v, θz; pitch plane w, θy) do
    // not couple, so each block is solved alone: an axisymmetric beam's degenerate
    // pitch/yaw pairs then come out as pure plane modes, not arbitrary mixtures.
    let group = |d: usize| match d % 6 {
        0 => 0,
        3 => 1,
        1 | 5 => 2,
        _ => 3,
    };
    let mut ev: Vec<f64> = Vec::with_capacity(nr);
    let mut vecs = DMatrix::zeros(nr, nr);
    for gi in 0..4 {
        let idx: Vec<usize> = (0..nr).filter(|&i| group(r[i]) == gi).collect();
        if idx.is_empty() {
            continue;
        }
        let sub = DMatrix::from_fn(idx.len(), idx.len(), |i, j| a[(idx[i], idx[j])]);
        let e = sub.symmetric_eigen();
        for k in 0..idx.len() {
            let col = ev.len();
            ev.push(e.eigenvalues[k]);
            for (i, &ri) in idx.iter().enumerate() {
                vecs[(ri, col)] = e.eigenvectors[(i, k)];
            }
        }
    }
    (minv_sqrt, ev, vecs)
}

/// A mode's shape on every dof (condensed dofs recovered), its largest translation
/// positive.
fn full_shape(
    y: nalgebra::DVectorView<f64>,
    minv_sqrt: &[f64],
    r: &[usize],
    c: &[usize],
    recover: &DMatrix<f64>,
    nd: usize,
) -> DVector<f64> {
    let nr = r.len();
    let xr = DVector::from_fn(nr, |i, _| y[i] * minv_sqrt[i]);
    let mut full = DVector::zeros(nd);
    for (i, &d) in r.iter().enumerate() {
        full[d] = xr[i];
    }
    if !c.is_empty() {
        let xc = recover * &xr;
        for (i, &d) in c.iter().enumerate() {
            full[d] = xc[i];
        }
    }
    // Fix the sign: largest translation positive.
    let (mut big, mut bv) = (0, 0.0);
    for i in 0..nd {
        if i % 6 < 3 && full[i].abs() > bv {
            bv = full[i].abs();
            big = i;
        }
    }
    if full[big] < 0.0 {
        full = -full;
    }
    full
}

/// The motion a mode is mostly made of, by kinetic-energy share: 0 axial, 1 yaw-plane
/// bending, 2 pitch-plane bending, 3 torsion.
fn motion_kind(full: &DVector<f64>, m: &DVector<f64>, ns: usize) -> usize {
    // Classify by kinetic-energy share of each motion type.
    let mut e = [0.0; 4]; // axial, v (yaw plane), w (pitch plane), torsion
    for i in 0..ns {
        e[0] += m[6 * i] * full[6 * i].powi(2);
        e[1] += m[6 * i + 1] * full[6 * i + 1].powi(2) + m[6 * i + 5] * full[6 * i + 5].powi(2);
        e[2] += m[6 * i + 2] * full[6 * i + 2].powi(2) + m[6 * i + 4] * full[6 * i + 4].powi(2);
        e[3] += m[6 * i + 3] * full[6 * i + 3].powi(2);
    }
    (0..4)
        .max_by(|&a, &b| e[a].partial_cmp(&e[b]).unwrap_or(std::cmp::Ordering::Equal))
        .unwrap_or(0)
}

/// The modes as vehicle-file TOML: `[[modes]]` (mass-normalized, the given damping)
/// and `[[gridpoints]]` with Φ/Ψ rows and the lumped masses (so eq. 11 is checked).
pub fn to_toml(b: &BeamModes, damping: f64) -> String {
    let mut out = String::new();
    out.push_str("# Generated by `flexmc beam`: mass-normalized free-free modes (rigid-body modes removed).\n");
    out.push_str(&format!(
        "# {} rigid-body modes removed.\n\n",
        b.rigid_removed
    ));
    for m in &b.modes {
        out.push_str(&format!(
            "[[modes]]\nname = \"{}\"\nfreq_hz = {:?}\ndamping = {:?}\ngen_mass = 1.0\n\n",
            m.name, m.freq_hz, damping
        ));
    }
    let fmt_row = |v: Vec<f64>| {
        format!(
            "[{}]",
            v.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    for (i, name) in b.station_names.iter().enumerate() {
        let rows = |which: &dyn Fn(&BeamMode) -> &DMatrix<f64>| {
            (0..3)
                .map(|d| fmt_row(b.modes.iter().map(|m| which(m)[(d, i)]).collect()))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let inr = b.inertias[i];
        out.push_str(&format!(
            "[[gridpoints]]\nname = \"{name}\"\nposition_m = [{:?}, 0.0, 0.0]\nmass_kg = {:?}\ninertia_kg_m2 = [[{:?}, 0.0, 0.0], [0.0, {:?}, 0.0], [0.0, 0.0, {:?}]]\nphi = [{}]\npsi = [{}]\n\n",
            b.x_m[i],
            b.masses[i],
            inr[0],
            inr[1],
            inr[2],
            rows(&|m| &m.phi),
            rows(&|m| &m.psi)
        ));
    }
    out
}
