//! Grid positions from NASTRAN bulk data (`.bdf`, `.dat`): `GRID` cards and the
//! rectangular coordinate systems `CORD2R` and `CORD1R` they refer to.
//!
//! Cards in small field (8 columns), large field (`GRID*`, 16 columns, continued on a
//! `*` line) and free field (commas), with continuation lines (a first field that is
//! blank or starts with `+` or `*`); `$` comments; `INCLUDE 'file'` followed relative
//! to the including file; `GRDSET` defaults for blank CP and CD. A file with executive
//! and case control is read from `BEGIN BULK` on. Positions are resolved into the
//! basic system (CP ≠ 0) and each grid keeps the rotation of its output system CD, in
//! which eigenvectors are printed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::PunchError;

/// A rectangular coordinate system resolved in the basic system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoordSys {
    /// Origin in basic, FEM length.
    pub origin: [f64; 3],
    /// Columns are the system's x, y, z unit axes in basic: v_basic = axes · v_local.
    pub axes: [[f64; 3]; 3],
}

impl CoordSys {
    /// The basic system.
    pub const BASIC: CoordSys = CoordSys {
        origin: [0.0; 3],
        axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// A vector given in this system, in basic axes.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| (0..3).map(|j| self.axes[i][j] * v[j]).sum())
    }

    /// A point given in this system, in basic.
    pub fn to_basic(&self, x: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(x);
        std::array::from_fn(|i| self.origin[i] + r[i])
    }
}

/// A grid point resolved in basic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BulkGrid {
    /// Position in basic, FEM length.
    pub basic: [f64; 3],
    /// Its output system (eigenvector components are printed in it).
    pub cd: u32,
}

/// The bulk data's grids and coordinate systems, resolved.
#[derive(Debug, Clone, Default)]
pub struct Bulk {
    /// Grid ID → position and output system.
    pub grids: BTreeMap<u64, BulkGrid>,
    /// Coordinate system ID → system (0, basic, included).
    pub systems: BTreeMap<u32, CoordSys>,
    /// Grids whose position or output system could not be resolved, with the reason
    /// (refused when a gridpoint uses one).
    pub unresolved_grids: BTreeMap<u64, String>,
    /// Systems that could not be resolved, with the reason.
    pub unresolved_systems: BTreeMap<u32, String>,
}

impl Bulk {
    /// A grid, or why the deck cannot place it.
    pub fn grid(&self, id: u64) -> Result<&BulkGrid, String> {
        self.grids.get(&id).ok_or_else(|| {
            self.unresolved_grids
                .get(&id)
                .cloned()
                .unwrap_or_else(|| format!("grid {id} has no GRID card in the bulk data"))
        })
    }

    /// Turns a grid's printed eigenvector row (in its CD system) into basic axes.
    pub fn to_basic_components(&self, grid: u64, v: [f64; 6]) -> Option<[f64; 6]> {
        let g = self.grids.get(&grid)?;
        let s = self.systems.get(&g.cd)?;
        let t = s.rotate([v[0], v[1], v[2]]);
        let r = s.rotate([v[3], v[4], v[5]]);
        Some([t[0], t[1], t[2], r[0], r[1], r[2]])
    }
}

/// One card: its name, its fields after the name (continuations joined), where it
/// starts.
struct Card {
    name: String,
    fields: Vec<String>,
    file: String,
    line: usize,
}

/// A card whose systems are not resolved yet.
enum Pending {
    Cord2r {
        rid: u32,
        abc: [[f64; 3]; 3],
    },
    Cord1r {
        g: [u64; 3],
    },
    /// Cylindrical or spherical: refused if anything refers to it.
    NotRectangular,
}

/// Reads the bulk data of `path` (and its includes).
pub fn read_bulk(path: &Path) -> Result<Bulk, PunchError> {
    let mut cards = Vec::new();
    read_cards(path, &mut cards, 0)?;
    resolve(&cards)
}

fn err(file: &str, line: usize, reason: String) -> PunchError {
    PunchError {
        path: file.to_string(),
        line,
        reason,
    }
}

/// Reads the cards of one file, following includes (at most 20 deep: a loop).
fn read_cards(path: &Path, cards: &mut Vec<Card>, depth: usize) -> Result<(), PunchError> {
    let shown = path.display().to_string();
    if depth > 20 {
        return Err(err(
            &shown,
            0,
            "INCLUDE nested more than 20 deep (an include loop?)".into(),
        ));
    }
    let text =
        std::fs::read_to_string(path).map_err(|e| err(&shown, 0, format!("cannot read: {e}")))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // Executive and case control come before BEGIN BULK; an include file is all bulk.
    let has_control = text.lines().any(|l| {
        l.trim_start()
            .to_ascii_uppercase()
            .starts_with("BEGIN BULK")
    });
    let mut in_bulk = !has_control;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let l = raw.split('$').next().unwrap_or("").trim_end();
        let upper = l.trim_start().to_ascii_uppercase();
        if upper.starts_with("BEGIN BULK") {
            in_bulk = true;
            continue;
        }
        if !in_bulk || l.trim().is_empty() {
            continue;
        }
        if upper.starts_with("ENDDATA") {
            break;
        }
        if upper.starts_with("INCLUDE") {
            let inc = include_path(&l.trim_start()[7..]).ok_or_else(|| {
                err(
                    &shown,
                    line,
                    format!("INCLUDE without a quoted file: '{}'", l.trim()),
                )
            })?;
            read_cards(&dir.join(inc), cards, depth + 1)?;
            continue;
        }
        let (first, rest) = split_fields(l);
        let continuation = first.is_empty() || first.starts_with('+') || first.starts_with('*');
        if continuation {
            let Some(card) = cards.last_mut() else {
                return Err(err(
                    &shown,
                    line,
                    "a continuation line before any card".into(),
                ));
            };
            card.fields.extend(rest);
        } else {
            cards.push(Card {
                name: first.trim_end_matches('*').to_ascii_uppercase(),
                fields: rest,
                file: shown.clone(),
                line,
            });
        }
    }
    Ok(())
}

fn include_path(s: &str) -> Option<PathBuf> {
    let s = s.trim();
    let q = s.chars().next().filter(|c| *c == '\'' || *c == '"')?;
    let inner = &s[1..];
    let end = inner.find(q)?;
    Some(PathBuf::from(&inner[..end]))
}

/// A line's first field and its data fields (the continuation marker of fixed-field
/// lines dropped): free field when it has a comma, large field when the first field
/// ends or starts with `*`, small field otherwise.
fn split_fields(l: &str) -> (String, Vec<String>) {
    if l.contains(',') {
        let mut f = l.split(',').map(|s| s.trim().to_string());
        let first = f.next().unwrap_or_default();
        // Fields 2–9 are data; a tenth is the continuation marker.
        return (first, f.take(8).collect());
    }
    let chars: Vec<char> = l.chars().collect();
    let field = |a: usize, b: usize| -> String {
        chars[a.min(chars.len())..b.min(chars.len())]
            .iter()
            .collect::<String>()
            .trim()
            .to_string()
    };
    let first = field(0, 8);
    let width = if first.ends_with('*') || first.starts_with('*') {
        16
    } else {
        8
    };
    let n = 64 / width;
    let rest = (0..n)
        .map(|i| field(8 + i * width, 8 + (i + 1) * width))
        .collect();
    (first, rest)
}

/// A NASTRAN real: `1.5`, `1.5E+3`, `1.5D3`, the exponent without its `E` (`1.5+3`,
/// `-2.-4`), an integer; blank is `None`.
fn real(s: &str) -> Option<Result<f64, ()>> {
    let s = s.trim();
    if s.is_empty() {
        return None;
    }
    let t = s.to_ascii_uppercase().replace('D', "E");
    let fixed = if t.contains('E') {
        t
    } else if let Some((p, _)) = t
        .char_indices()
        .skip(1)
        .find(|(_, c)| *c == '+' || *c == '-')
    {
        format!("{}E{}", &t[..p], &t[p..])
    } else {
        t
    };
    Some(
        fixed
            .parse::<f64>()
            .map_err(|_| ())
            .and_then(|v| if v.is_finite() { Ok(v) } else { Err(()) }),
    )
}

impl Card {
    fn get(&self, i: usize) -> &str {
        self.fields.get(i).map(String::as_str).unwrap_or("")
    }

    fn err(&self, reason: String) -> PunchError {
        err(&self.file, self.line, format!("{}: {reason}", self.name))
    }

    fn int(&self, i: usize, what: &str, blank: Option<u64>) -> Result<u64, PunchError> {
        let s = self.get(i).trim();
        if s.is_empty() {
            return blank.ok_or_else(|| self.err(format!("{what} (field {}) is blank", i + 2)));
        }
        s.parse().map_err(|_| {
            self.err(format!(
                "{what} (field {}): '{s}' is not a non-negative integer",
                i + 2
            ))
        })
    }

    fn real(&self, i: usize, what: &str) -> Result<f64, PunchError> {
        match real(self.get(i)) {
            None => Ok(0.0),
            Some(Ok(v)) => Ok(v),
            Some(Err(())) => Err(self.err(format!(
                "{what} (field {}): '{}' is not a number",
                i + 2,
                self.get(i)
            ))),
        }
    }

    fn point(&self, i: usize, what: &str) -> Result<[f64; 3], PunchError> {
        Ok([
            self.real(i, &format!("{what}1"))?,
            self.real(i + 1, &format!("{what}2"))?,
            self.real(i + 2, &format!("{what}3"))?,
        ])
    }
}

/// Resolves every system and grid into basic.
fn resolve(cards: &[Card]) -> Result<Bulk, PunchError> {
    let (mut cp_default, mut cd_default) = (0u32, 0u32);
    for c in cards.iter().filter(|c| c.name == "GRDSET") {
        cp_default = c.int(1, "CP", Some(0))? as u32;
        cd_default = c.int(5, "CD", Some(0))? as u32;
    }
    let mut pending: BTreeMap<u32, (Pending, &Card)> = BTreeMap::new();
    // Grid → (CP, X in CP, CD, card).
    let mut raw: BTreeMap<u64, (u32, [f64; 3], u32, &Card)> = BTreeMap::new();
    for c in cards {
        match c.name.as_str() {
            "GRID" => {
                let id = c.int(0, "ID", None)?;
                let cp = c.int(1, "CP", Some(cp_default as u64))? as u32;
                let x = c.point(2, "X")?;
                let cd = c.int(5, "CD", Some(cd_default as u64))? as u32;
                if let Some(prev) = raw.insert(id, (cp, x, cd, c)) {
                    return Err(c.err(format!(
                        "grid {id} defined twice (first at {}:{})",
                        prev.3.file, prev.3.line
                    )));
                }
            }
            "CORD2R" => {
                let cid = c.int(0, "CID", None)? as u32;
                let rid = c.int(1, "RID", Some(0))? as u32;
                let abc = [c.point(2, "A")?, c.point(5, "B")?, c.point(8, "C")?];
                add_system(&mut pending, cid, Pending::Cord2r { rid, abc }, c)?;
            }
            "CORD1R" => {
                // Up to two systems per card: CIDA G1A G2A G3A CIDB G1B G2B G3B.
                for k in 0..2 {
                    let base = 4 * k;
                    if k == 1 && c.get(base).trim().is_empty() {
                        break;
                    }
                    let cid = c.int(base, "CID", None)? as u32;
                    let g = [
                        c.int(base + 1, "G1", None)?,
                        c.int(base + 2, "G2", None)?,
                        c.int(base + 3, "G3", None)?,
                    ];
                    add_system(&mut pending, cid, Pending::Cord1r { g }, c)?;
                }
            }
            "CORD2C" | "CORD2S" | "CORD1C" | "CORD1S" => {
                let cid = c.int(0, "CID", None)? as u32;
                add_system(&mut pending, cid, Pending::NotRectangular, c)?;
                if c.name.starts_with("CORD1") && !c.get(4).trim().is_empty() {
                    let cid = c.int(4, "CID", None)? as u32;
                    add_system(&mut pending, cid, Pending::NotRectangular, c)?;
                }
            }
            _ => {}
        }
    }
    let mut bulk = Bulk::default();
    bulk.systems.insert(0, CoordSys::BASIC);
    // Systems and grids depend on each other (CORD2R on its RID, CORD1R on its grids'
    // CP): resolve whatever is ready until nothing changes.
    loop {
        let mut progress = false;
        for (id, (cp, x, cd, _)) in &raw {
            if bulk.grids.contains_key(id) {
                continue;
            }
            if let Some(s) = bulk.systems.get(cp) {
                bulk.grids.insert(
                    *id,
                    BulkGrid {
                        basic: s.to_basic(*x),
                        cd: *cd,
                    },
                );
                progress = true;
            }
        }
        let ready: Vec<u32> = pending
            .iter()
            .filter(|(_, (p, _))| match p {
                Pending::Cord2r { rid, .. } => bulk.systems.contains_key(rid),
                Pending::Cord1r { g, .. } => g.iter().all(|g| bulk.grids.contains_key(g)),
                Pending::NotRectangular => false,
            })
            .map(|(id, _)| *id)
            .collect();
        for id in ready {
            let (p, c) = pending.remove(&id).expect("ready systems are pending");
            let (a, b, cc) = match p {
                Pending::Cord2r { rid, abc, .. } => {
                    let r = bulk.systems[&rid];
                    (r.to_basic(abc[0]), r.to_basic(abc[1]), r.to_basic(abc[2]))
                }
                Pending::Cord1r { g, .. } => (
                    bulk.grids[&g[0]].basic,
                    bulk.grids[&g[1]].basic,
                    bulk.grids[&g[2]].basic,
                ),
                Pending::NotRectangular => unreachable!("never ready"),
            };
            bulk.systems
                .insert(id, system_from_points(a, b, cc).map_err(|r| c.err(r))?);
            progress = true;
        }
        if !progress {
            break;
        }
    }
    // What could not be resolved is refused only where a used grid needs it.
    for (id, (p, c)) in &pending {
        let why = match p {
            Pending::NotRectangular => format!(
                "coordinate system {id} ({}:{}) is not rectangular (only CORD2R and CORD1R are read)",
                c.file, c.line
            ),
            Pending::Cord2r { rid, .. } => format!(
                "coordinate system {id} ({}:{}): its reference system {rid} is not defined (or the systems refer to each other)",
                c.file, c.line
            ),
            Pending::Cord1r { g } => format!(
                "coordinate system {id} ({}:{}): grids {g:?} are not all defined (or depend on this system)",
                c.file, c.line
            ),
        };
        bulk.unresolved_systems.insert(*id, why);
    }
    for (id, (cp, _, cd, c)) in &raw {
        let missing = |s: u32, what: &str| {
            let why = bulk
                .unresolved_systems
                .get(&s)
                .cloned()
                .unwrap_or_else(|| format!("coordinate system {s} is not defined"));
            format!(
                "GRID {id} ({}:{}): its {what} system {s}: {why}",
                c.file, c.line
            )
        };
        if !bulk.grids.contains_key(id) {
            bulk.unresolved_grids
                .insert(*id, missing(*cp, "position (CP)"));
        } else if !bulk.systems.contains_key(cd) {
            bulk.unresolved_grids
                .insert(*id, missing(*cd, "output (CD)"));
            bulk.grids.remove(id);
        }
    }
    Ok(bulk)
}

fn add_system<'c>(
    pending: &mut BTreeMap<u32, (Pending, &'c Card)>,
    cid: u32,
    p: Pending,
    c: &'c Card,
) -> Result<(), PunchError> {
    if cid == 0 {
        return Err(c.err("CID 0 is the basic system and cannot be redefined".into()));
    }
    if let Some((_, prev)) = pending.insert(cid, (p, c)) {
        return Err(c.err(format!(
            "coordinate system {cid} defined twice (first at {}:{})",
            prev.file, prev.line
        )));
    }
    Ok(())
}

/// The rectangular system with origin `a`, z axis towards `b`, and `c` in its x–z
/// plane (x towards `c`'s side).
fn system_from_points(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Result<CoordSys, String> {
    let sub = |p: [f64; 3], q: [f64; 3]| [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    let cross = |p: [f64; 3], q: [f64; 3]| {
        [
            p[1] * q[2] - p[2] * q[1],
            p[2] * q[0] - p[0] * q[2],
            p[0] * q[1] - p[1] * q[0],
        ]
    };
    let unit = |p: [f64; 3]| -> Option<[f64; 3]> {
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        (n > 0.0 && n.is_finite()).then(|| [p[0] / n, p[1] / n, p[2] / n])
    };
    let z = unit(sub(b, a)).ok_or("points A and B coincide: no z axis")?;
    let y = unit(cross(z, sub(c, a))).ok_or("point C lies on the z axis: no x-z plane")?;
    let x = cross(y, z);
    Ok(CoordSys {
        origin: a,
        axes: [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]],
    })
}
