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
