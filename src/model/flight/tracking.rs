//! Mode tracking between mass states: the coordinates modes are compared on (a beam's
//! own mass matrix, or the vehicle's gridpoints) and the MAC matching with sign
//! alignment.

use super::VehicleFile;

/// The coordinates modes are compared on: each mode's shape as a vector (in the
/// state's current mode order) and a weight per entry (a lumped mass matrix).
#[derive(Debug, Clone)]
pub(super) struct Basis {
    pub(super) shapes: Vec<Vec<f64>>,
    pub(super) weights: Vec<f64>,
}

/// A `[beam]` state's basis: every station's translation and rotation weighted by its
/// lumped mass and rotary inertia — the beam's own mass matrix, in which its modes are
/// orthonormal, so that neighbouring states' modes separate cleanly (a vehicle's few
/// gridpoints cannot tell its higher modes apart).
pub(super) fn beam_basis(b: &crate::model::beam::BeamModes) -> Basis {
    let shapes = b
        .modes
        .iter()
        .map(|m| {
            (0..b.x_m.len())
                .flat_map(|k| {
                    let (f, p) = (m.phi.column(k), m.psi.column(k));
                    [f[0], f[1], f[2], p[0], p[1], p[2]]
                })
                .collect()
        })
        .collect();
    let weights = b
        .masses
        .iter()
        .zip(&b.inertias)
        .flat_map(|(m, i)| [*m, *m, *m, i[0], i[1], i[2]])
        .collect();
    Basis { shapes, weights }
}

/// A state's basis on its gridpoints: their lumped masses and rotary inertias when
/// the file gives them, else 1 on translations and L² on rotations (L: the RMS
/// distance of the gridpoints from their centroid, so both count alike).
pub(super) fn gridpoint_basis(d: &VehicleFile) -> Basis {
    let g = &d.gridpoints;
    let massive = g.iter().any(|p| p.mass_kg > 0.0);
    let n = g.len().max(1) as f64;
    let c: [f64; 3] = std::array::from_fn(|k| g.iter().map(|p| p.position_m[k]).sum::<f64>() / n);
    let l2 = g
        .iter()
        .map(|p| {
            (0..3)
                .map(|k| (p.position_m[k] - c[k]).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / n;
    let l2 = if l2 > 0.0 { l2 } else { 1.0 };
    let weights = g
        .iter()
        .flat_map(|p| {
            let (wt, wr) = if massive {
                let i = &p.inertia_kg_m2;
                (p.mass_kg, (i[0][0] + i[1][1] + i[2][2]) / 3.0)
            } else {
                (1.0, l2)
            };
            [wt, wt, wt, wr, wr, wr]
        })
        .collect();
    let at = |rows: &Vec<Vec<f64>>, r: usize, k: usize| {
        rows.get(r)
            .and_then(|row| row.get(k))
            .copied()
            .unwrap_or(0.0)
    };
    let shapes = (0..d.modes.len())
        .map(|k| {
            g.iter()
                .flat_map(|p| {
                    [
                        at(&p.phi, 0, k),
                        at(&p.phi, 1, k),
                        at(&p.phi, 2, k),
                        at(&p.psi, 0, k),
                        at(&p.psi, 1, k),
                        at(&p.psi, 2, k),
                    ]
                })
                .collect()
        })
        .collect();
    Basis { shapes, weights }
}

/// Matches `b`'s modes to `a`'s on their bases (the same points, `a`'s weights),
/// then reorders, renames and sign-aligns `b` — its modes, its gridpoint rows and its
/// basis — in place; for each of `a`'s modes, its partner's index in `b` as it was, the
/// Why the modes of two mass states cannot be matched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// The states' modes are given on different points.
    #[error("the two states' modes are given on different points (gridpoints or beam stations differ): they cannot be compared")]
    DifferentPoints,
    /// A mode of the earlier state matches none of the later one's well enough.
    #[error("mode '{mode}' ({freq_hz:.4} Hz) has no partner with MAC ≥ {mac_min} (best: '{best}' at {best_freq_hz:.4} Hz, MAC {best_mac:.3}{}): a mode crossing or a changed mode set", if *taken { ", taken by a closer match" } else { "" })]
    NoPartner {
        /// The earlier state's mode.
        mode: String,
        /// Its frequency, Hz.
        freq_hz: f64,
        /// The MAC threshold.
        mac_min: f64,
        /// The best candidate.
        best: String,
        /// Its frequency, Hz.
        best_freq_hz: f64,
        /// Their MAC.
        best_mac: f64,
        /// Whether the best candidate went to a closer match.
        taken: bool,
    },
}

/// MAC, and the sign-deciding product a_iᵀ W b_j.
pub(super) fn track(
    a: &VehicleFile,
    ba: &Basis,
    b: &mut VehicleFile,
    bb: &mut Basis,
    mac_min: f64,
) -> Result<Vec<(usize, f64, f64)>, TrackError> {
    let (pa, pb) = (a.modes.len(), b.modes.len());
    if pa == 0 {
        return Ok(Vec::new());
    }
    if ba.weights.len() != bb.weights.len() || ba.shapes.len() != pa || bb.shapes.len() != pb {
        return Err(TrackError::DifferentPoints);
    }
    let w = &ba.weights;
    let dot =
        |x: &[f64], y: &[f64]| -> f64 { x.iter().zip(y).zip(w).map(|((p, q), w)| w * p * q).sum() };
    let mut pairs = Vec::new();
    for (i, x) in ba.shapes.iter().enumerate() {
        for (j, y) in bb.shapes.iter().enumerate() {
            let (xx, yy, xy) = (dot(x, x), dot(y, y), dot(x, y));
            let mac = if xx > 0.0 && yy > 0.0 {
                xy * xy / (xx * yy)
            } else {
                0.0
            };
            pairs.push((mac, i, j, xy));
        }
    }
    pairs.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)).then(p.2.cmp(&q.2)));
    let mut of_a: Vec<Option<(usize, f64, f64)>> = vec![None; pa];
    let mut used = vec![false; pb];
    for (mac, i, j, xy) in &pairs {
        if of_a[*i].is_none() && !used[*j] && *mac >= mac_min {
            of_a[*i] = Some((*j, *mac, *xy));
            used[*j] = true;
        }
    }
    let mut order = Vec::with_capacity(pa);
    for (i, m) in of_a.into_iter().enumerate() {
        let Some(m) = m else {
            let best = pairs
                .iter()
                .find(|p| p.1 == i)
                .map_or((0.0, 0), |p| (p.0, p.2));
            return Err(TrackError::NoPartner {
                mode: a.modes[i].name.clone(),
                freq_hz: a.modes[i].freq_hz,
                mac_min,
                best: b.modes[best.1].name.clone(),
                best_freq_hz: b.modes[best.1].freq_hz,
                best_mac: best.0,
                taken: used[best.1],
            });
        };
        order.push(m);
    }
    let sign = |xy: f64| if xy < 0.0 { -1.0 } else { 1.0 };
    b.modes = order
        .iter()
        .enumerate()
        .map(|(i, (j, _, _))| {
            let mut m = b.modes[*j].clone();
            m.name = a.modes[i].name.clone();
            m
        })
        .collect();
    bb.shapes = order
        .iter()
        .map(|(j, _, xy)| bb.shapes[*j].iter().map(|x| sign(*xy) * x).collect())
        .collect();
    for g in &mut b.gridpoints {
        for rows in [&mut g.phi, &mut g.psi] {
            for row in rows.iter_mut() {
                let old = std::mem::take(row);
                *row = order
                    .iter()
                    .map(|(j, _, xy)| sign(*xy) * old.get(*j).copied().unwrap_or(0.0))
                    .collect();
            }
        }
    }
    Ok(order)
}
