//! `[modal] base_from_gpwg`: the FEM's rigid mass properties (the grid point weight
//! generator of an f06, `schema::nastran::Gpwg`) as the vehicle's `[base]`.
//!
//! The generator's mass, CG and inertia about the CG are in the FEM's units and basic
//! system, its mass divided by `PARAM,WTMASS`. They become SI in the vehicle frame as
//! the modes do (docs/nastran.md): mass m·w·c_M, CM = origin + c_L·R·(p_ref + r_cg),
//! inertia w·c_M·c_L²·R·J·Rᵀ with R the signed-axis map and p_ref the reference
//! point's basic position (a grid's needs the deck, `[modal] bulk`).

use std::path::Path;

use super::modal::{read_deck, units_and_axes};
use crate::schema::nastran;
use crate::schema::vehicle::{base_unset, BaseBody, ModalRef, VehicleFile};
use crate::schema::InputError;

type Ctx<'a> = crate::schema::Ctx<'a, InputError>;

/// Fills `def.base` from the f06 `m.base_from_gpwg` names when the file left `[base]`
/// out; with a typed `[base]`, returns what differs (a note for the vehicle's
/// warnings). `path` is the vehicle file (FEM files are relative to it).
pub fn apply(def: &mut VehicleFile, m: &ModalRef, path: &Path) -> Result<Vec<String>, InputError> {
    let Some((base, shown)) = base_of(m, path)? else {
        return Ok(Vec::new());
    };
    if base_unset(&def.base) {
        def.base = base;
        return Ok(Vec::new());
    }
    Ok(residual(&def.base, &base, &shown).into_iter().collect())
}

/// The base body the f06 `m.base_from_gpwg` gives (with the f06's name), or `None`
/// without one; `path` is the file holding `m` (FEM files are relative to it).
pub fn base_of(m: &ModalRef, path: &Path) -> Result<Option<(BaseBody, String)>, InputError> {
    let Some(f) = &m.base_from_gpwg else {
        return Ok(None);
    };
    let name = path.display().to_string();
    let c = Ctx::new(&name);
    let dir = path.parent().unwrap_or(Path::new("."));
    let file = dir.join(f);
    let shown = file.display().to_string();
    let text = std::fs::read_to_string(&file).map_err(|source| InputError::Io {
        path: shown.clone(),
        source,
    })?;
    let g = nastran::parse_gpwg(&text, &shown).map_err(super::modal::punch_err)?;
    Ok(Some((to_vehicle(&g, m, dir, (&shown, c))?, shown)))
}

/// The generator's properties in SI and the vehicle frame.
fn to_vehicle(
    g: &nastran::Gpwg,
    m: &ModalRef,
    dir: &Path,
    (shown, c): (&str, Ctx),
) -> Result<BaseBody, InputError> {
    let (c_l, c_m, rot) = units_and_axes(m, c)?;
    let w = c.positive("modal.gpwg_wtmass", m.gpwg_wtmass)?;
    let reference = if g.reference_point == 0 {
        [0.0; 3]
    } else {
        let deck = read_deck(m, dir, c)?.ok_or_else(|| {
            c.err(
                "modal.base_from_gpwg",
                format!(
                    "{shown}: the generator's REFERENCE POINT is grid {}: name the deck in modal.bulk to place it",
                    g.reference_point
                ),
            )
        })?;
        deck.grid(g.reference_point)
            .map_err(|why| {
                c.err(
                    "modal.base_from_gpwg",
                    format!("{shown}: reference point: {why}"),
                )
            })?
            .basic
    };
    let cg: [f64; 3] = std::array::from_fn(|k| reference[k] + g.cg_from_reference[k]);
    let turn = |v: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|j| rot[i][j] * v[j]).sum())
    };
    let cg_v = turn(cg);
    let s = w * c_m * c_l * c_l;
    let mut j = [[0.0; 3]; 3];
    for (a, row) in j.iter_mut().enumerate() {
        for (b, x) in row.iter_mut().enumerate() {
            *x = s
                * (0..3)
                    .map(|p| {
                        (0..3)
                            .map(|q| rot[a][p] * g.inertia_cg[p][q] * rot[b][q])
                            .sum::<f64>()
                    })
                    .sum::<f64>();
        }
    }
    Ok(BaseBody {
        mass_kg: w * c_m * g.mass,
        cm_m: std::array::from_fn(|k| m.origin_m[k] + c_l * cg_v[k]),
        inertia_kg_m2: j,
    })
}

/// What differs between the typed base and the FEM's, beyond 0.1 % of the mass or
/// the largest inertia and 1 mm of CM.
fn residual(typed: &BaseBody, fem: &BaseBody, shown: &str) -> Option<String> {
    let dm = (typed.mass_kg - fem.mass_kg) / fem.mass_kg;
    let dcm = (0..3)
        .map(|k| (typed.cm_m[k] - fem.cm_m[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let big = fem
        .inertia_kg_m2
        .iter()
        .flatten()
        .fold(0.0_f64, |a, x| a.max(x.abs()));
    let dj = (0..9)
        .map(|k| (typed.inertia_kg_m2[k / 3][k % 3] - fem.inertia_kg_m2[k / 3][k % 3]).abs())
        .fold(0.0, f64::max)
        / big.max(f64::MIN_POSITIVE);
    (dm.abs() > 1e-3 || dcm > 1e-3 || dj > 1e-3).then(|| {
        format!(
            "[base] differs from the FEM's grid point weight generator ({shown}): mass {:.6} kg vs {:.6} kg ({:+.3} %), CM {:?} m vs {:?} m ({dcm:.4} m apart), inertia up to {:.3} % of its largest entry (FEM: {:?} kg m²); the residual is mass the FEM has and the vehicle puts elsewhere (slosh, effectors) or a stale model",
            typed.mass_kg,
            fem.mass_kg,
            100.0 * dm,
            typed.cm_m,
            fem.cm_m,
            100.0 * dj,
            fem.inertia_kg_m2
        )
    })
}
