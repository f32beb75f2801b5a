//! `[modal]`: FEM normal modes mapped into a vehicle (formats and conversions: docs/nastran.md).
//!
//! The file's modes (`schema::nastran`: punch, f06 or neutral table) are converted to
//! flexmc's conventions in this order:
//!
//! 1. **Units to SI, keeping the FEM's modal coordinate**: a translation row T (FEM
//!    length per unit coordinate) becomes c_L T, a rotation row R (rad per unit
//!    coordinate) stays R, and the generalized mass m (FEM mass × length² per unit
//!    coordinate²; 1 for MASS normalization) becomes m c_M c_L². The kinetic energy
//!    ½ m q̇² is then the same number in joules.
//! 2. **Frame**: flexmc's axis i is the signed FEM axis `axes[i]`, a proper rotation
//!    (translations and rotations, both vectors in a right-handed frame, turn alike).
//!    Positions come from the vehicle file's gridpoints (an eigenvector output carries
//!    no grid coordinates), so the FEM origin does not enter.
//! 3. **Normalization**: shapes divided by √m′ (unit generalized mass, flexmc's η in
//!    kg^½ m), or kept with `gen_mass = m′` when `keep_gen_mass` — the same dynamics.
//!
//! Rigid-body modes (below `rigid_below_hz`) are removed and reported; the kept modes
//! are named `fem<n>` after their FEM mode number.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::schema::nastran::{self, FemModes, PunchError};
use crate::schema::vehicle::{Gridpoint, ModalRef, Mode, VehicleFile};
use crate::schema::InputError;

type Ctx<'a> = crate::schema::Ctx<'a, InputError>;

/// What an import kept and removed.
#[derive(Debug, Clone, Default)]
pub struct ModalSummary {
    /// The FEM file read.
    pub file: String,
    /// Kept modes: (FEM mode number, frequency Hz), in coordinate order.
    pub kept: Vec<(u32, f64)>,
    /// Rigid-body modes removed: (FEM mode number, frequency Hz).
    pub rigid_removed: Vec<(u32, f64)>,
    /// Elastic modes in the file not kept by the selection.
    pub not_selected: usize,
    /// Scalar points skipped while reading.
    pub scalar_points_skipped: usize,
    /// Length and mass factors to SI.
    pub length_m: f64,
    /// kg per FEM mass unit.
    pub mass_kg: f64,
}

pub(crate) fn punch_err(e: PunchError) -> InputError {
    InputError::Parse {
        path: e.path,
        line: e.line,
        column: 0,
        field: "modal".into(),
        message: e.reason,
    }
}

/// m per FEM length unit.
pub fn length_factor(unit: &str) -> Option<f64> {
    Some(match unit {
        "m" => 1.0,
        "mm" => 1e-3,
        "cm" => 1e-2,
        "in" => 0.0254,
        "ft" => 0.3048,
        _ => return None,
    })
}

/// kg per FEM mass unit (slinch = lbf·s²/in = 0.45359237 × 9.80665 / 0.0254 kg).
pub fn mass_factor(unit: &str) -> Option<f64> {
    Some(match unit {
        "kg" => 1.0,
        "t" => 1e3,
        "slinch" => 0.453_592_37 * 9.806_65 / 0.0254,
        "slug" => 0.453_592_37 * 9.806_65 / 0.3048,
        _ => return None,
    })
}

/// Reads any supported FEM output by its extension.
pub fn read_fem(path: &Path) -> Result<FemModes, InputError> {
    let shown = path.display().to_string();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let text = || {
        std::fs::read_to_string(path).map_err(|source| InputError::Io {
            path: shown.clone(),
            source,
        })
    };
    let m = match ext.as_str() {
        "pch" | "punch" => nastran::parse_punch(&text()?, &shown).map_err(punch_err)?,
        "f06" => nastran::parse_f06(&text()?, &shown).map_err(punch_err)?,
        "csv" | "parquet" => nastran::read_neutral(path).map_err(punch_err)?,
        "op2" => {
            let bytes = std::fs::read(path).map_err(|source| InputError::Io {
                path: shown.clone(),
                source,
            })?;
            nastran::read_op2(&bytes, &shown).map_err(punch_err)?
        }
        _ => {
            return Err(Ctx::new(&shown).err(
                "modal.file",
                format!(
                    "'.{ext}': expected a punch file (.pch), printed output (.f06), OP2 binary output (.op2) or a neutral table (.csv, .parquet)"
                ),
            ))
        }
    };
    Ok(m)
}

/// The FEM's length and mass factors to SI and its axis map, checked.
pub(crate) fn units_and_axes(
    m: &ModalRef,
    c: Ctx,
) -> Result<(f64, f64, [[f64; 3]; 3]), InputError> {
    let c_l = length_factor(&m.length_unit).ok_or_else(|| {
        c.err(
            "modal.length_unit",
            format!("'{}': expected m, mm, cm, in or ft", m.length_unit),
        )
    })?;
    let c_m = mass_factor(&m.mass_unit).ok_or_else(|| {
        c.err(
            "modal.mass_unit",
            format!("'{}': expected kg, t, slinch or slug", m.mass_unit),
        )
    })?;
    Ok((c_l, c_m, axis_map(&m.axes, c)?))
}

/// The signed-axis map of `axes`: row i of the result picks flexmc's axis i from FEM
/// components.
pub(crate) fn axis_map(axes: &[String; 3], c: Ctx) -> Result<[[f64; 3]; 3], InputError> {
    let mut r = [[0.0; 3]; 3];
    let mut used = [false; 3];
    for (i, a) in axes.iter().enumerate() {
        let t = a.trim();
        let (sign, name) = match t.strip_prefix('-') {
            Some(n) => (-1.0, n),
            None => (1.0, t.strip_prefix('+').unwrap_or(t)),
        };
        let j = match name {
            "x" | "X" => 0,
            "y" | "Y" => 1,
            "z" | "Z" => 2,
            _ => {
                return Err(c.err(
                    format!("modal.axes[{i}]"),
                    format!("'{a}': expected x, y or z with an optional sign"),
                ))
            }
        };
        if used[j] {
            return Err(c.err(
                "modal.axes",
                format!("FEM axis {name} is used twice: {axes:?} is not a permutation"),
            ));
        }
        used[j] = true;
        r[i][j] = sign;
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if det < 0.0 {
        return Err(c.err(
            "modal.axes",
            format!(
                "{axes:?} is a reflection: a right-handed FEM frame maps to flexmc's by a rotation (flip the sign of one axis)"
            ),
        ));
    }
    Ok(r)
}

/// Resolves `[modal]` in place: fills `modes` and the Φ/Ψ rows of every gridpoint that
/// names a `fem_grid`; afterwards the definition is an ordinary vehicle file. `path` is
/// the vehicle file (FEM files are relative to it).
pub fn expand_modal(
    def: &mut VehicleFile,
    path: &Path,
) -> Result<Option<ModalSummary>, InputError> {
    let Some(m) = def.modal.take() else {
        return Ok(None);
    };
    let name = path.display().to_string();
    if !def.modes.is_empty() || def.elastic_matrices.is_some() || def.beam.is_some() {
        return Err(Ctx::new(&name).err(
            "modal",
            "give one elastic model: [modal], [beam] or [[modes]] / [elastic_matrices]",
        ));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let (modes, summary) = map_modes(&m, &mut def.gridpoints, dir, &name)?;
    def.modes = modes;
    Ok(Some(summary))
}

/// `dir/given`, or an error naming `field` (a copied vehicle file loses its relative
/// references: say which field referred to the file and where it was looked for).
fn existing(dir: &Path, given: &str, field: &str, c: Ctx) -> Result<PathBuf, InputError> {
    let p = dir.join(given);
    if p.is_file() {
        return Ok(p);
    }
    Err(c.err(
        field,
        format!(
            "'{given}': no such file ({}; a relative path is resolved against the folder of this file)",
            p.display()
        ),
    ))
}

/// The mapping itself: the modes `m` selects, and the Φ/Ψ rows of every gridpoint
/// naming a `fem_grid` (filled in place). FEM files are relative to `dir`; `name`
/// names the mapping's own file in errors.
pub fn map_modes(
    m: &ModalRef,
    gridpoints: &mut [Gridpoint],
    dir: &Path,
    name: &str,
) -> Result<(Vec<Mode>, ModalSummary), InputError> {
    let c = Ctx::new(name);
    if m.file.trim().is_empty() {
        return Err(c.err("modal.file", "missing: which FEM output to read"));
    }
    let (c_l, c_m, rot) = units_and_axes(m, c)?;
    let normalized = match m.normalization.as_str() {
        "mass" => true,
        "max" | "point" => false,
        other => {
            return Err(c.err(
                "modal.normalization",
                format!("'{other}': expected mass, max or point"),
            ))
        }
    };
    c.non_negative("modal.rigid_below_hz", m.rigid_below_hz)?;
    let fem_path = existing(dir, &m.file, "modal.file", c)?;
    let shown = fem_path.display().to_string();
    let mut fem = read_fem(&fem_path)?;
    load_subcase(&mut fem, m, &shown, c)?;
    nastran::check_complete(&fem, &shown).map_err(punch_err)?;
    if let Some(g) = &m.gen_mass_file {
        let gp = existing(dir, g, "modal.gen_mass_file", c)?;
        let mut gm = read_fem(&gp)?;
        load_subcase(&mut gm, m, &gp.display().to_string(), c)?;
        for md in &mut fem.modes {
            if let Some(src) = gm
                .modes
                .iter()
                .find(|x| x.mode == md.mode && x.gen_mass.is_some())
            {
                md.gen_mass = src.gen_mass;
            }
        }
    }

    // Rigid-body modes, then the selection, in frequency order.
    let mut order: Vec<usize> = (0..fem.modes.len()).collect();
    order.sort_by(|&a, &b| {
        fem.modes[a]
            .eigenvalue
            .total_cmp(&fem.modes[b].eigenvalue)
            .then(fem.modes[a].mode.cmp(&fem.modes[b].mode))
    });
    let mut summary = ModalSummary {
        file: shown.clone(),
        scalar_points_skipped: fem.scalar_points_skipped,
        length_m: c_l,
        mass_kg: c_m,
        ..Default::default()
    };
    let elastic = split_rigid(m, &fem, &order, &mut summary, (&shown, c))?;
    let chosen = select_modes(m, &fem, &elastic, &shown, c)?;
    if chosen.is_empty() {
        return Err(c.err("modal", "the selection keeps no mode"));
    }
    summary.not_selected = elastic.len() - chosen.len();

    // Damping: the table, then the one value, then the file's own column.
    let table = damping_table(m, &fem, &chosen, c)?;

    let mut modes = Vec::new();
    let mut scale = Vec::new();
    for &i in &chosen {
        let md = &fem.modes[i];
        let gm_fem = match (normalized, md.gen_mass) {
            (true, None) => 1.0,
            (true, Some(g)) => {
                if (g - 1.0).abs() > 1e-4 {
                    return Err(c.err(
                        "modal.normalization",
                        format!(
                            "mode {}: the file's generalized mass is {g}, not 1: MAX- or POINT-normalized shapes? (set normalization)",
                            md.mode
                        ),
                    ));
                }
                g
            }
            (false, Some(g)) if g.is_finite() && g > 0.0 => g,
            (false, _) => {
                return Err(c.err(
                    "modal.normalization",
                    format!(
                        "mode {}: {} normalization needs the generalized mass, which {} does not give (a punch file has none: name the run's f06 in gen_mass_file)",
                        md.mode, m.normalization, shown
                    ),
                ))
            }
        };
        let gm_si = gm_fem * c_m * c_l * c_l;
        let damping = match (table.get(&md.mode), m.damping, md.damping) {
            (Some(z), _, _) => *z,
            (None, Some(z), _) => z,
            (None, None, Some(z)) => z,
            (None, None, None) => {
                return Err(c.err(
                    "modal.damping",
                    format!(
                        "no damping for mode {}: give damping (one ζ) or damping_table",
                        md.mode
                    ),
                ))
            }
        };
        let (s, gen_mass) = if m.keep_gen_mass {
            (1.0, gm_si)
        } else {
            (1.0 / gm_si.sqrt(), 1.0)
        };
        scale.push(s);
        summary.kept.push((md.mode, md.freq_hz()));
        modes.push(Mode {
            name: format!("fem{}", md.mode),
            freq_hz: md.freq_hz(),
            damping,
            gen_mass,
        });
    }

    unique_names(gridpoints, c)?;
    let bulk = read_deck(m, dir, c)?;
    let frame = Frame {
        c_l,
        rot: &rot,
        bulk: bulk.as_ref().map(|b| (b, m.origin_m)),
    };
    fill_gridpoints(gridpoints, &fem, &chosen, &scale, &frame, (&shown, c))?;
    Ok((modes, summary))
}

/// The elastic modes (indices in `order`'s frequency order); the rigid-body ones go
/// to `summary`. A negative eigenvalue far from zero is refused.
fn split_rigid(
    m: &ModalRef,
    fem: &FemModes,
    order: &[usize],
    summary: &mut ModalSummary,
    (shown, c): (&str, Ctx),
) -> Result<Vec<usize>, InputError> {
    let mut elastic = Vec::new();
    for &i in order {
        let md = &fem.modes[i];
        // A negative eigenvalue far from zero is a mechanism or a bad constraint in the
        // FEM, not a rigid-body mode to drop.
        let neg_hz = (-md.eigenvalue).max(0.0).sqrt() / std::f64::consts::TAU;
        if neg_hz >= m.rigid_below_hz {
            return Err(c.err(
                "modal",
                format!(
                    "{shown}: mode {} has the eigenvalue {:e} (an imaginary {neg_hz:.4} Hz, above rigid_below_hz = {} Hz): a mechanism or bad constraint in the FEM, not a rigid-body mode",
                    md.mode, md.eigenvalue, m.rigid_below_hz
                ),
            ));
        }
        if md.freq_hz() < m.rigid_below_hz {
            summary.rigid_removed.push((md.mode, md.freq_hz()));
        } else {
            elastic.push(i);
        }
    }
    Ok(elastic)
}

/// Keeps one superelement's and subcase's modes: the ones asked for, or the only ones
/// there are.
fn load_subcase(fem: &mut FemModes, m: &ModalRef, shown: &str, c: Ctx) -> Result<(), InputError> {
    let pick = |what: &str, want: Option<u32>, mut have: Vec<u32>| -> Result<u32, InputError> {
        have.sort_unstable();
        have.dedup();
        match (want, have.as_slice()) {
            (Some(s), _) if have.contains(&s) => Ok(s),
            (Some(s), _) => Err(c.err(
                format!("modal.{what}"),
                format!("{shown} has no {what} {s} ({what}s: {have:?})"),
            )),
            (None, [one]) => Ok(*one),
            (None, _) => Err(c.err(
                format!("modal.{what}"),
                format!("{shown} has modes of {what}s {have:?}: say which one ({what} = n)"),
            )),
        }
    };
    let se = pick(
        "superelement",
        m.superelement,
        fem.modes.iter().map(|x| x.superelement).collect(),
    )?;
    fem.modes.retain(|x| x.superelement == se);
    let sub = pick(
        "subcase",
        m.subcase,
        fem.modes.iter().map(|x| x.subcase).collect(),
    )?;
    fem.modes.retain(|x| x.subcase == sub);
    Ok(())
}

/// The elastic modes `m` keeps (indices into `fem.modes`, frequency order): exactly
/// one of `count`, `band_hz` or `ids`.
fn select_modes(
    m: &ModalRef,
    fem: &nastran::FemModes,
    elastic: &[usize],
    shown: &str,
    c: Ctx,
) -> Result<Vec<usize>, InputError> {
    Ok(match (&m.count, &m.band_hz, &m.ids) {
        (Some(n), None, None) => {
            if *n > elastic.len() {
                return Err(c.err(
                    "modal.count",
                    format!(
                        "{n} modes asked for; {} has {} elastic modes above {} Hz",
                        shown,
                        elastic.len(),
                        m.rigid_below_hz
                    ),
                ));
            }
            if *n > 0 && *n < elastic.len() {
                let (a, b) = (&fem.modes[elastic[n - 1]], &fem.modes[elastic[*n]]);
                if (a.freq_hz() - b.freq_hz()).abs() <= 1e-6 * b.freq_hz() {
                    return Err(c.err(
                        "modal.count",
                        format!(
                            "keeping {n} modes splits the degenerate pair {} / {} at {:.6} Hz; keep {} or {}",
                            a.mode,
                            b.mode,
                            b.freq_hz(),
                            n - 1,
                            n + 1
                        ),
                    ));
                }
            }
            elastic[..*n].to_vec()
        }
        (None, Some([lo, hi]), None) => {
            c.non_negative("modal.band_hz[0]", *lo)?;
            c.non_negative("modal.band_hz[1]", *hi)?;
            if lo > hi {
                return Err(c.err(
                    "modal.band_hz",
                    format!("[{lo}, {hi}] is not a band (lo ≤ hi)"),
                ));
            }
            elastic
                .iter()
                .copied()
                .filter(|&i| {
                    let f = fem.modes[i].freq_hz();
                    f >= *lo && f <= *hi
                })
                .collect()
        }
        (None, None, Some(ids)) => {
            let mut out = Vec::new();
            for id in ids {
                let Some(i) = fem.modes.iter().position(|x| x.mode == *id) else {
                    return Err(c.err(
                        "modal.ids",
                        format!("mode {id} has no eigenvector in {shown}"),
                    ));
                };
                if !elastic.contains(&i) {
                    return Err(c.err(
                        "modal.ids",
                        format!(
                            "mode {id} ({:.3e} Hz) is a rigid-body mode (below rigid_below_hz = {} Hz)",
                            fem.modes[i].freq_hz(),
                            m.rigid_below_hz
                        ),
                    ));
                }
                if out.contains(&i) {
                    return Err(c.err("modal.ids", format!("mode {id} is listed twice")));
                }
                out.push(i);
            }
            out
        }
        _ => {
            return Err(c.err(
                "modal",
                "say which modes to keep with exactly one of count, band_hz or ids",
            ))
        }
    })
}

/// Fills the Φ/Ψ rows of every gridpoint naming a `fem_grid` from the kept modes
/// (`scale`: each mode's normalization), in the vehicle's frame (`rot`) and metres.
/// Every gridpoint named once (a map's duplicate would be written out twice).
fn unique_names(gridpoints: &[Gridpoint], c: Ctx) -> Result<(), InputError> {
    let mut seen = std::collections::BTreeSet::new();
    match gridpoints
        .iter()
        .enumerate()
        .find(|(_, g)| !seen.insert(g.name.as_str()))
    {
        Some((i, g)) => Err(c.err(
            format!("gridpoints[{i}].name"),
            format!("'{}' names an earlier gridpoint too", g.name),
        )),
        None => Ok(()),
    }
}

/// The FEM deck `bulk` names, read (with its origin checked).
pub(crate) fn read_deck(
    m: &ModalRef,
    dir: &Path,
    c: Ctx,
) -> Result<Option<nastran::Bulk>, InputError> {
    let Some(b) = &m.bulk else {
        return Ok(None);
    };
    c.vec3("modal.origin_m", &m.origin_m)?;
    Ok(Some(nastran::read_bulk(&dir.join(b)).map_err(punch_err)?))
}

/// How FEM numbers become the vehicle's: the length factor, the axis map, and the
/// deck (with the FEM origin's place in the vehicle frame) when `bulk` names one.
struct Frame<'a> {
    c_l: f64,
    rot: &'a [[f64; 3]; 3],
    bulk: Option<(&'a nastran::Bulk, [f64; 3])>,
}

/// The deck's position of `id` in the vehicle frame, checked against a typed one.
fn deck_position(
    g: &Gridpoint,
    gi: usize,
    id: u64,
    (bulk, origin): (&nastran::Bulk, [f64; 3]),
    f: &Frame,
    c: Ctx,
) -> Result<[f64; 3], InputError> {
    let b = bulk.grids.get(&id).ok_or_else(|| {
        c.err(
            format!("gridpoints[{gi}].fem_grid"),
            format!(
                "grid {id} (gridpoint '{}') has no GRID card in the bulk data",
                g.name
            ),
        )
    })?;
    let p: [f64; 3] = std::array::from_fn(|d| {
        origin[d] + f.c_l * (0..3).map(|j| f.rot[d][j] * b.basic[j]).sum::<f64>()
    });
    if !crate::schema::vehicle::position_unset(&g.position_m) {
        let off = (0..3)
            .map(|d| (g.position_m[d] - p[d]).powi(2))
            .sum::<f64>()
            .sqrt();
        if !(off <= 1e-6) {
            return Err(c.err(
                format!("gridpoints[{gi}].position_m"),
                format!(
                    "{:?} m, but grid {id} of the bulk data is at {p:?} m in the vehicle frame ({off:.3e} m apart): leave position_m out or make them agree",
                    g.position_m
                ),
            ));
        }
    }
    Ok(p)
}

fn fill_gridpoints(
    gridpoints: &mut [Gridpoint],
    fem: &nastran::FemModes,
    chosen: &[usize],
    scale: &[f64],
    f: &Frame,
    (shown, c): (&str, Ctx),
) -> Result<(), InputError> {
    let (c_l, rot) = (f.c_l, f.rot);
    for (gi, g) in gridpoints.iter_mut().enumerate() {
        let Some(id) = g.fem_grid else {
            if g.phi.is_empty() && g.psi.is_empty() && g.station.is_none() {
                return Err(c.err(
                    format!("gridpoints[{}].fem_grid", g.name),
                    "with [modal], a gridpoint needs a fem_grid (or explicit phi and psi)",
                ));
            }
            continue;
        };
        if !g.phi.is_empty() || !g.psi.is_empty() || g.station.is_some() {
            return Err(c.err(
                format!("gridpoints[{}]", g.name),
                "give a fem_grid or phi/psi rows (or a station), not more than one",
            ));
        }
        let first = &fem.modes[chosen[0]];
        if !first.grids.contains_key(&id) {
            let known: Vec<String> = first.grids.keys().take(8).map(|k| k.to_string()).collect();
            return Err(c.err(
                format!("gridpoints[{gi}].fem_grid"),
                format!(
                    "grid {id} (gridpoint '{}') is not in {shown} ({} grids: {}{})",
                    g.name,
                    first.grids.len(),
                    known.join(", "),
                    if first.grids.len() > 8 { ", …" } else { "" }
                ),
            ));
        }
        if let Some(b) = f.bulk {
            g.position_m = deck_position(g, gi, id, b, f, c)?;
        }
        let (mut phi, mut psi) = (vec![Vec::new(); 3], vec![Vec::new(); 3]);
        for (k, &i) in chosen.iter().enumerate() {
            let mut v = fem.modes[i].grids[&id];
            if let (Some((b, _)), false) = (f.bulk, fem.in_basic) {
                // Printed in the grid's output system CD: into basic first.
                v = b
                    .to_basic_components(id, v)
                    .expect("the grid and its CD were resolved");
            }
            for d in 0..3 {
                let (mut t, mut r) = (0.0, 0.0);
                for j in 0..3 {
                    t += rot[d][j] * v[j];
                    r += rot[d][j] * v[3 + j];
                }
                phi[d].push(t * c_l * scale[k]);
                psi[d].push(r * scale[k]);
            }
        }
        g.phi = phi;
        g.psi = psi;
        g.fem_grid = None;
    }
    Ok(())
}

/// The per-mode damping table, checked: every mode it names is kept, every ζ ≥ 0
/// (and `damping`, the one value, too).
fn damping_table(
    m: &ModalRef,
    fem: &nastran::FemModes,
    chosen: &[usize],
    c: Ctx,
) -> Result<BTreeMap<u32, f64>, InputError> {
    let table: BTreeMap<u32, f64> = m.damping_table.iter().copied().collect();
    for (id, z) in &m.damping_table {
        if !chosen.iter().any(|&i| fem.modes[i].mode == *id) {
            return Err(c.err(
                "modal.damping_table",
                format!("mode {id} is not among the kept modes"),
            ));
        }
        c.non_negative(&format!("modal.damping_table[mode {id}]"), *z)?;
    }
    if let Some(z) = m.damping {
        c.non_negative("modal.damping", z)?;
    }
    Ok(table)
}
