//! Independent writers of NASTRAN SOL 103 output for the import tests, following the
//! documented layouts (docs/nastran.md), apart from `src/`'s readers: the punch file
//! (80-column records, sequence number in 73–80, `$` headers, `G` + `-CONT-` records)
//! and the f06 printed output (page headers, the eigenvalue table, eigenvector tables
//! that continue across pages).

/// NASTRAN's E13.6 number (`-1.234568E-01`: 7 significant digits, a signed two-digit
/// exponent) right-justified in an 18-column field.
pub fn e(x: f64) -> String {
    format!("{:>18}", e13(x))
}

/// The bare E13.6 text.
pub fn e13(x: f64) -> String {
    let s = format!("{x:.6E}");
    let (mant, exp) = s.split_once('E').unwrap();
    let exp: i32 = exp.parse().unwrap();
    let sign = if exp < 0 { '-' } else { '+' };
    format!("{mant}E{sign}{:02}", exp.abs())
}

/// A punch writer: records padded to 72 columns and numbered in 73–80.
pub struct Writer {
    pub out: String,
    pub seq: usize,
}

impl Writer {
    pub fn new() -> Writer {
        Writer {
            out: String::new(),
            seq: 0,
        }
    }
    pub fn rec(&mut self, s: &str) {
        self.seq += 1;
        self.out.push_str(&format!("{s:<72}{:>8}\n", self.seq));
    }
    pub fn header(&mut self, title: &str, subcase: u32) {
        self.rec(&format!("$TITLE   = {title}"));
        self.rec("$SUBTITLE=");
        self.rec("$LABEL   =");
        self.rec("$EIGENVECTOR");
        self.rec("$REAL OUTPUT");
        self.rec(&format!("$SUBCASE ID = {subcase:>11}"));
    }
    pub fn mode(&mut self, lambda: f64, mode: u32, grids: &[(u64, [f64; 6])], scalar: Option<u64>) {
        self.rec(&format!(
            "$EIGENVALUE = {}  MODE = {mode:>5}",
            e(lambda).trim()
        ));
        for (id, v) in grids {
            self.rec(&format!(
                "{id:>10}       G{}{}{}",
                e(v[0]),
                e(v[1]),
                e(v[2])
            ));
            self.rec(&format!(
                "-CONT-            {}{}{}",
                e(v[3]),
                e(v[4]),
                e(v[5])
            ));
        }
        if let Some(s) = scalar {
            self.rec(&format!("{s:>10}       S{}", e(0.5)));
        }
    }
}

/// One mode for the writers: eigenvalue (rad/s)², mode number, generalized mass, and
/// (grid, T1..R3) rows.
pub struct Mode {
    pub lambda: f64,
    pub id: u32,
    pub gen_mass: f64,
    pub grids: Vec<(u64, [f64; 6])>,
}

/// A punch file of `modes` (one subcase).
pub fn punch(title: &str, modes: &[Mode]) -> String {
    let mut w = Writer::new();
    w.header(title, 1);
    for m in modes {
        w.mode(m.lambda, m.id, &m.grids, None);
    }
    w.out
}

/// A punch file of `modes` as a solver punches them: every mode with its whole header
/// (`$TITLE` … `$EIGENVALUE`), in `subcase`.
pub fn punch_per_mode(title: &str, modes: &[Mode], subcase: u32) -> String {
    let mut w = Writer::new();
    for m in modes {
        w.header(title, subcase);
        w.mode(m.lambda, m.id, &m.grids, None);
    }
    w.out
}

/// Whose page layout an f06 has.
#[derive(Clone, Copy, Debug)]
pub enum Vendor {
    /// The layout of the original tests: title, blank subtitle, `SUBCASE 1` on its own.
    Plain,
    /// MSC: `MSC.NASTRAN JOB CREATED ON … PAGE n`, subtitle, `SUBCASE n` on its own line.
    Msc,
    /// Simcenter (NX): the title, the program and version, `PAGE n`; the label line
    /// carries `SUBCASE n` at its right.
    Simcenter,
}

/// f06 printed output of `modes`: the eigenvalue table, then each eigenvector table, a
/// new page every `rows_per_page` grid rows (the table continuing with its repeated
/// `EIGENVALUE =` / `CYCLES =` header). Zeros print as `0.0`, as NASTRAN does.
pub fn f06(title: &str, modes: &[Mode], rows_per_page: usize) -> String {
    f06_as(Vendor::Plain, title, modes, rows_per_page, 1, None)
}

/// [`f06`] in a vendor's page layout, for `subcase`, with `SUPERELEMENT n` on the
/// pages when `superelement` is given.
pub fn f06_as(
    vendor: Vendor,
    title: &str,
    modes: &[Mode],
    rows_per_page: usize,
    subcase: u32,
    superelement: Option<u32>,
) -> String {
    let mut out = String::new();
    let mut page = 0;
    let se = superelement
        .map(|s| format!("SUPERELEMENT {s:<8}"))
        .unwrap_or_default();
    let mut new_page = |out: &mut String| {
        page += 1;
        match vendor {
            Vendor::Plain => {
                out.push_str(&format!(
                    "1    {title:<60}DECEMBER  18, 2026  FLEXMC-TEST   PAGE {page:>5}\n"
                ));
                out.push_str(&format!("     {:<60}\n", ""));
                out.push_str(&format!("0{:>108}{se}SUBCASE {subcase}\n", ""));
            }
            Vendor::Msc => {
                out.push_str(&format!(
                    "1    MSC.NASTRAN JOB CREATED ON 18-DEC-26 AT 09:12:44                       DECEMBER  18, 2026  MSC Nastran 11/ 7/25   PAGE {page:>5}\n"
                ));
                out.push_str(&format!("     {title:<60}\n"));
                out.push_str(&format!("0{:>100}{se}SUBCASE {subcase}\n", ""));
            }
            Vendor::Simcenter => {
                out.push_str(&format!(
                    "1    {title:<60}DECEMBER  18, 2026  SIMCENTER NASTRAN 2406   PAGE {page:>5}\n"
                ));
                out.push_str("     FREE-FREE NORMAL MODES\n");
                out.push_str(&format!(
                    "0    MODES OF THE STACK{:>74}{se}SUBCASE {subcase}\n",
                    ""
                ));
            }
        }
    };
    let f = |x: f64| {
        if x == 0.0 {
            format!("{:>15}", "0.0")
        } else {
            format!("{:>15}", e13(x))
        }
    };
    new_page(&mut out);
    out.push_str("                                              R E A L   E I G E N V A L U E S\n");
    out.push_str("   MODE    EXTRACTION      EIGENVALUE            RADIANS             CYCLES            GENERALIZED         GENERALIZED\n");
    out.push_str("    NO.       ORDER                                                                       MASS              STIFFNESS\n");
    for (k, m) in modes.iter().enumerate() {
        let w = m.lambda.abs().sqrt();
        out.push_str(&format!(
            "{:>9}{:>10}        {}        {}        {}        {}        {}\n",
            m.id,
            k + 1,
            e13(m.lambda),
            e13(w),
            e13(w / std::f64::consts::TAU),
            e13(m.gen_mass),
            e13(m.gen_mass * m.lambda)
        ));
    }
    for m in modes {
        let head = |out: &mut String| {
            out.push_str(&format!("      EIGENVALUE = {}\n", e13(m.lambda)));
            out.push_str(&format!(
                "          CYCLES = {}         R E A L   E I G E N V E C T O R   N O . {:>10}\n",
                e13(m.lambda.abs().sqrt() / std::f64::consts::TAU),
                m.id
            ));
            out.push_str(" \n");
            out.push_str("      POINT ID.   TYPE          T1             T2             T3             R1             R2             R3\n");
        };
        new_page(&mut out);
        head(&mut out);
        for (r, (id, v)) in m.grids.iter().enumerate() {
            if r > 0 && r % rows_per_page == 0 {
                new_page(&mut out);
                head(&mut out);
            }
            out.push_str(&format!(
                "0{id:>13}      G   {}{}{}{}{}{}\n",
                f(v[0]),
                f(v[1]),
                f(v[2]),
                f(v[3]),
                f(v[4]),
                f(v[5])
            ));
        }
    }
    out
}

/// A rigid body of point masses as the grid point weight generator sees it: mass,
/// CG relative to the reference point, and inertia about the CG (products with their
/// tensor sign), all by direct sums over the points.
pub struct RigidSums {
    pub mass: f64,
    pub cg: [f64; 3],
    pub inertia_cg: [[f64; 3]; 3],
}

/// The grid point weight generator block of `masses` (mass, basic position) about
/// the reference point `reference` at `ref_pos`, each printed mass divided by
/// `wtmass`: MO = Σ m AᵀA with A = [1, −[d×]] the rigid-body motion of a point at d
/// from the reference (u + θ × d), S = 1, the mass and CG per direction, I(S), I(Q)
/// and Q = 1. Returns the text and the sums.
pub fn gpwg(
    reference: u64,
    ref_pos: [f64; 3],
    masses: &[(f64, [f64; 3])],
    wtmass: f64,
) -> (String, RigidSums) {
    let mut mo = [[0.0; 6]; 6];
    let (mut mt, mut first) = (0.0, [0.0; 3]);
    for (m, r) in masses {
        let d = [r[0] - ref_pos[0], r[1] - ref_pos[1], r[2] - ref_pos[2]];
        // A: 3 × 6, u_point = A q.
        let a = [
            [1.0, 0.0, 0.0, 0.0, d[2], -d[1]],
            [0.0, 1.0, 0.0, -d[2], 0.0, d[0]],
            [0.0, 0.0, 1.0, d[1], -d[0], 0.0],
        ];
        for i in 0..6 {
            for j in 0..6 {
                mo[i][j] += m * (0..3).map(|k| a[k][i] * a[k][j]).sum::<f64>();
            }
        }
        mt += m;
        for k in 0..3 {
            first[k] += m * d[k];
        }
    }
    let cg = first.map(|x| x / mt);
    let mut j = [[0.0; 3]; 3];
    for (m, r) in masses {
        let rho: [f64; 3] = std::array::from_fn(|k| r[k] - ref_pos[k] - cg[k]);
        let rr: f64 = rho.iter().map(|x| x * x).sum();
        for a in 0..3 {
            for b in 0..3 {
                j[a][b] += m * (if a == b { rr } else { 0.0 } - rho[a] * rho[b]);
            }
        }
    }
    let p = |x: f64| format!(" {:>13}", e13(x / wtmass));
    let row = |v: &[f64]| {
        format!(
            "{:>22}*{} *\n",
            "",
            v.iter().map(|x| p(*x)).collect::<String>()
        )
    };
    let mut s = format!(
        "{:>27}O U T P U T   F R O M   G R I D   P O I N T   W E I G H T   G E N E R A T O R\n0{:>53}REFERENCE POINT = {reference:>8}\n{:>64}M O\n",
        "", "", ""
    );
    for r in &mo {
        s += &row(r);
    }
    s += &format!("{:>65}S\n", "");
    let one = |i: usize| -> [f64; 3] { std::array::from_fn(|k| if k == i { wtmass } else { 0.0 }) };
    for i in 0..3 {
        s += &row(&one(i));
    }
    s += &format!("{:>31}DIRECTION\n{:>26}MASS AXIS SYSTEM (S)     MASS              X-C.G.        Y-C.G.        Z-C.G.\n", "", "");
    for (i, n) in ["X", "Y", "Z"].iter().enumerate() {
        let c: Vec<String> = (0..3)
            .map(|k| e13(if k == i { 0.0 } else { cg[k] }))
            .collect();
        s += &format!(
            "{:>34}{:>15}{:>18}{:>14}{:>14}\n",
            n,
            e13(mt / wtmass),
            c[0],
            c[1],
            c[2]
        );
    }
    s += &format!("{:>64}I(S)\n", "");
    for r in &j {
        s += &row(r);
    }
    s += &format!("{:>64}I(Q)\n", "");
    for i in 0..3 {
        let mut line = format!("{:>43}*", "");
        for k in 0..3 {
            line += &if k == i {
                p(j[i][i])
            } else {
                format!(" {:>13}", "")
            };
        }
        s += &(line + " *\n");
    }
    s += &format!("{:>65}Q\n", "");
    for i in 0..3 {
        s += &row(&one(i));
    }
    (
        s,
        RigidSums {
            mass: mt,
            cg,
            inertia_cg: j,
        },
    )
}
