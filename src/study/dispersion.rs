//! Dispersions: targets addressed by paths into the vehicle file, distributions,
//! correlated groups (Gaussian copula), simple random and Latin hypercube sampling,
//! and per-sample random streams keyed by (master seed, sample id), so a sample's
//! draws never depend on thread count, shard split or resume.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use serde_json::Value;

pub use super::dist::{norm_cdf, norm_quantile, Apply, Dist, DistError};
pub use crate::schema::dispersion::{CorrelationDef, DispersionDef, DistKind, Scheme};

use crate::model::vehicle::{Vehicle, VehicleFile};
use crate::schema::path::{self as defpath, Path, Selector, Step};

/// A bad dispersion or correlation (the field error every input shares).
pub use crate::schema::FieldError as DispersionError;

impl DispersionDef {
    fn to_dist(&self) -> Result<Dist, DistError> {
        let need = |v: Option<f64>, field: &'static str| {
            v.ok_or_else(|| DistError::Missing {
                dist: format!("{:?}", self.dist),
                field,
            })
        };
        let d = match self.dist {
            DistKind::Normal => Dist::Normal {
                mean: self.mean.unwrap_or(0.0),
                sigma: self.sigma,
                three_sigma: self.three_sigma,
            },
            DistKind::TruncatedNormal => Dist::TruncatedNormal {
                mean: self.mean.unwrap_or(0.0),
                sigma: self.sigma,
                three_sigma: self.three_sigma,
                lower: need(self.lower, "lower")?,
                upper: need(self.upper, "upper")?,
            },
            DistKind::Uniform => Dist::Uniform {
                lower: need(self.lower, "lower")?,
                upper: need(self.upper, "upper")?,
            },
            DistKind::Triangular => Dist::Triangular {
                lower: need(self.lower, "lower")?,
                mode: need(self.mode, "mode")?,
                upper: need(self.upper, "upper")?,
            },
            DistKind::Lognormal => Dist::Lognormal {
                median: self.median.unwrap_or(1.0),
                sigma_ln: need(self.sigma_ln, "sigma_ln")?,
            },
            DistKind::Choice => Dist::Choice {
                values: self.values.clone(),
                weights: self.weights.clone(),
            },
        };
        if matches!(self.apply, Apply::Absolute)
            && matches!(self.dist, DistKind::Normal | DistKind::TruncatedNormal)
            && self.mean.is_none()
        {
            return Err(DistError::NoMean);
        }
        d.validate()?;
        Ok(d)
    }
}

/// One random dimension: a dispersion applied to one element (or to all elements
/// when shared, and to every flight condition).
#[derive(Debug, Clone)]
pub struct Dim {
    /// Column name in the samples table: the resolved path.
    pub name: String,
    /// The draw's distribution.
    pub dist: Dist,
    /// How the draw changes the nominal value.
    pub apply: Apply,
    /// Every numeric leaf this draw changes.
    leaves: Vec<Vec<Step>>,
    /// The dispersion (index in the study) it comes from.
    pub source: usize,
}

/// The sampler of a study: dimensions, correlation, scheme and seed.
#[derive(Debug, Clone)]
pub struct Sampler {
    /// One dimension per dispersed parameter (or shared group).
    pub dims: Vec<Dim>,
    /// Master seed.
    pub seed: u64,
    /// Dispersed samples N.
    pub n_samples: u64,
    /// Random or Latin hypercube.
    pub scheme: Scheme,
    /// (dimension indices, lower Cholesky factor of the correlation).
    groups: Vec<(Vec<usize>, DMatrix<f64>)>,
    /// LHS: per dimension, a keyed permutation of the N strata (computed on demand,
    /// so the sampler's memory does not grow with N).
    strata: Vec<Permutation>,
    /// Sobol': the scrambled point set and the number of replicates.
    sobol: Option<(super::sobol::SobolPoints, u64)>,
}

/// A keyed pseudo-random permutation of 0..n: a 4-round Feistel network on the
/// smallest even-bit domain ≥ n, cycle-walked into range (Black & Rogaway). A
/// bijection by construction, O(1) memory, the same for any thread or shard.
#[derive(Debug, Clone)]
struct Permutation {
    n: u64,
    half_bits: u32,
    keys: [u64; 4],
}

impl Permutation {
    fn new(n: u64, key: u64) -> Permutation {
        let mut half_bits = 1;
        while 1u128 << (2 * half_bits) < n as u128 {
            half_bits += 1;
        }
        let k0 = splitmix(key);
        Permutation {
            n,
            half_bits,
            keys: [k0, splitmix(k0), splitmix(k0 ^ 1), splitmix(k0 ^ 2)],
        }
    }
    fn feistel(&self, x: u64) -> u64 {
        let mask = (1u64 << self.half_bits) - 1;
        let (mut l, mut r) = (x >> self.half_bits, x & mask);
        for k in self.keys {
            let f = splitmix(r ^ k) & mask;
            (l, r) = (r, l ^ f);
        }
        (l << self.half_bits) | r
    }
    fn at(&self, i: u64) -> u64 {
        let mut x = self.feistel(i);
        while x >= self.n {
            x = self.feistel(x);
        }
        x
    }
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Resolves a target path to groups of leaves: each group is one independent element
/// (`[*]` over a list other than `conditions` splits groups unless `shared`). Every
/// leaf must be a real number of the typed definition (a count or an id cannot be
/// dispersed).
fn resolve(
    root: &Value,
    typed: &VehicleFile,
    path: &str,
    shared: bool,
) -> Result<Vec<(String, Vec<Vec<Step>>)>, defpath::PathError> {
    let parsed = Path::parse(path)?;
    let matches = defpath::select(root, &parsed)?;
    let mut typed = typed.clone();
    // Grouped by the labels `[*]` picked ("/a/b"): the order of the dimensions, and so
    // of the draws, is that of these keys.
    let mut groups: BTreeMap<String, (String, Vec<Vec<Step>>)> = BTreeMap::new();
    for m in matches {
        let (display, key) = if shared {
            (shared_display(&parsed), String::new())
        } else {
            (
                m.display.clone(),
                m.picked.iter().map(|l| format!("/{l}")).collect(),
            )
        };
        let leaves = defpath::numbers_under(m.value, &m.steps, &display)?;
        if leaves.is_empty() {
            return Err(defpath::PathError::NotNumeric {
                at: display,
                reason: "holds no number".into(),
            });
        }
        if leaves
            .iter()
            .any(|l| defpath::number_at(&mut typed, l).is_none())
        {
            return Err(defpath::PathError::NotNumeric {
                at: display,
                reason: "not a real-valued field (a count or an id cannot be dispersed)".into(),
            });
        }
        groups
            .entry(key)
            .or_insert_with(|| (display, Vec::new()))
            .1
            .extend(leaves);
    }
    Ok(groups.into_values().collect())
}

/// The column name of a shared draw: the path with its selectors as written (`[*]`
/// stays `[*]`).
fn shared_display(p: &Path) -> String {
    p.segments()
        .iter()
        .map(|s| {
            let mut t = s.key.clone();
            for sel in &s.selectors {
                match sel {
                    Selector::All => t.push_str("[*]"),
                    Selector::Index(i) => t.push_str(&format!("[{i}]")),
                    Selector::Name(n) => t.push_str(&format!("[{n}]")),
                }
            }
            t
        })
        .collect::<Vec<_>>()
        .join(".")
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The independent random stream of one sample (ChaCha12, keyed by seed and id).
pub fn sample_rng(seed: u64, sample_id: u64) -> rand::rngs::ChaCha12Rng {
    rand::rngs::ChaCha12Rng::seed_from_u64(splitmix(seed ^ splitmix(sample_id)))
}

/// A uniform in the open interval (0, 1).
fn open_unit(rng: &mut impl rand::Rng) -> f64 {
    loop {
        let u: f64 = rng.random();
        if u > 0.0 {
            return u;
        }
    }
}

/// Why a sample's dispersed vehicle is refused (the sample is rejected, not failed).
#[derive(Debug, thiserror::Error)]
pub enum Rejection {
    /// A draw made a value NaN or infinite.
    #[error("dispersed vehicle is not representable: {column} = {value}")]
    NotFinite {
        /// The samples-table column of the dimension.
        column: String,
        /// The value it produced.
        value: f64,
    },
    /// The dispersed definition fails the vehicle's validation.
    #[error(transparent)]
    Invalid(#[from] crate::model::vehicle::VehicleError),
}

/// The outcome of applying one sample.
#[derive(Debug)]
pub struct Applied {
    /// The applied value of each dimension (the draw for a vector target).
    pub values: Vec<f64>,
    /// The dispersed vehicle, or why it is unphysical.
    pub vehicle: Result<Vehicle, Rejection>,
}

impl Sampler {
    /// Builds the sampler of a study against its nominal vehicle (JSON form). `path`
    /// names the study file in messages.
    pub fn new(
        path: &str,
        nominal: &VehicleFile,
        defs: &[DispersionDef],
        correlations: &[CorrelationDef],
        n_samples: u64,
        seed: u64,
        scheme: Scheme,
    ) -> Result<Sampler, DispersionError> {
        let e = |field: String, reason: String| DispersionError {
            path: path.to_string(),
            field,
            reason,
        };
        if n_samples == 0 {
            return Err(e(
                "samples".into(),
                "the sample count must be at least 1".into(),
            ));
        }
        let root = serde_json::to_value(nominal).map_err(|x| e("vehicle".into(), x.to_string()))?;
        let all_paths = defpath::numeric_paths(&root);
        let mut dims = Vec::new();
        for (i, d) in defs.iter().enumerate() {
            let f = format!("dispersions[{i}]");
            let dist = d
                .to_dist()
                .map_err(|r| e(format!("{f} ({})", d.target), r.to_string()))?;
            let groups = resolve(&root, nominal, &d.target, d.shared).map_err(|r| {
                let mut near: Vec<(usize, &String)> = all_paths
                    .iter()
                    .map(|p| (edit_distance(p, &d.target), p))
                    .collect();
                near.sort();
                let sugg: Vec<&str> = near.iter().take(3).map(|(_, p)| p.as_str()).collect();
                e(
                    format!("{f}.target"),
                    format!(
                        "cannot resolve '{}': {r}; nearest valid paths: {}",
                        d.target,
                        sugg.join(", ")
                    ),
                )
            })?;
            for (name, leaves) in groups {
                dims.push(Dim {
                    name,
                    dist: dist.clone(),
                    apply: d.apply,
                    leaves,
                    source: i,
                });
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for d in &dims {
            if !names.insert(d.name.clone()) {
                return Err(e(
                    "dispersions".into(),
                    format!("'{}' is dispersed twice", d.name),
                ));
            }
        }
        // Correlated groups.
        let mut groups = Vec::new();
        for (gi, c) in correlations.iter().enumerate() {
            let f = format!("correlations[{gi}]");
            let members: Vec<usize> = (0..dims.len())
                .filter(|&k| defs[dims[k].source].group.as_deref() == Some(c.group.as_str()))
                .collect();
            let n = members.len();
            if n == 0 {
                return Err(e(
                    format!("{f}.group"),
                    format!("no dispersion is in group '{}'", c.group),
                ));
            }
            if c.matrix.len() != n || c.matrix.iter().any(|r| r.len() != n) {
                return Err(e(
                    format!("{f}.matrix"),
                    format!(
                        "group '{}' has {n} dimensions; the matrix must be {n}×{n}",
                        c.group
                    ),
                ));
            }
            let m = DMatrix::from_fn(n, n, |i, j| c.matrix[i][j]);
            if m.iter().any(|x| !x.is_finite())
                || (&m - m.transpose()).abs().max() > 1e-12
                || (0..n).any(|i| (m[(i, i)] - 1.0).abs() > 1e-12)
            {
                return Err(e(
                    format!("{f}.matrix"),
                    "a correlation matrix must be symmetric with a unit diagonal".into(),
                ));
            }
            let chol = m.clone().cholesky().ok_or_else(|| {
                let ev = m.symmetric_eigen().eigenvalues;
                e(
                    format!("{f}.matrix"),
                    format!(
                        "correlation matrix is not positive definite (smallest eigenvalue {:.4e})",
                        ev.min()
                    ),
                )
            })?;
            groups.push((members, chol.l()));
        }
        for (k, d) in dims.iter().enumerate() {
            if let Some(g) = &defs[d.source].group {
                if !correlations.iter().any(|c| &c.group == g) {
                    return Err(e(
                        format!("dispersions[{}].group", d.source),
                        format!("group '{g}' has no [[correlations]] entry"),
                    ));
                }
                let _ = k;
            }
        }
        // LHS strata: a keyed permutation per dimension.
        let mut strata = Vec::new();
        if scheme == Scheme::LatinHypercube {
            for k in 0..dims.len() {
                let key = splitmix(seed ^ 0xA5A5_5A5A_0F0F_F0F0) ^ (u64::MAX - k as u64);
                strata.push(Permutation::new(n_samples, key));
            }
        }
        if scheme == Scheme::Saltelli {
            saltelli_design(dims.len(), !groups.is_empty(), n_samples)
                .map_err(|(field, reason)| e(field.into(), reason))?;
        }
        let sobol = match scheme {
            Scheme::Sobol => Some((
                sobol_points(dims.len(), seed).map_err(|r| e("scheme".into(), r))?,
                1,
            )),
            _ => None,
        };
        Ok(Sampler {
            dims,
            seed,
            n_samples,
            scheme,
            groups,
            strata,
            sobol,
        })
    }

    /// The same sampler with `r` Sobol' replicates (sample i in replicate (i − 1) mod
    /// r); refused for other schemes unless r = 1 (`path` names the study file).
    pub fn with_replicates(mut self, path: &str, r: u64) -> Result<Sampler, DispersionError> {
        let e = |reason: String| DispersionError {
            path: path.to_string(),
            field: "replicates".into(),
            reason,
        };
        if r == 0 {
            return Err(e("must be at least 1".into()));
        }
        match &mut self.sobol {
            Some((_, reps)) => *reps = r,
            None if r == 1 => {}
            None => return Err(e(format!("{r} replicates need scheme = \"sobol\""))),
        }
        Ok(self)
    }

    /// The uniforms of a dispersed sample (ids 1..=N), before the copula.
    pub fn uniforms(&self, sample_id: u64) -> Vec<f64> {
        if let Some((points, reps)) = &self.sobol {
            let i = sample_id - 1;
            let (n, r) = (i / reps, i % reps);
            return (0..self.dims.len())
                .map(|k| points.uniform(n, k, r))
                .collect();
        }
        if self.scheme == Scheme::Saltelli {
            return self.saltelli_uniforms(sample_id);
        }
        let mut rng = sample_rng(self.seed, sample_id);
        let raw: Vec<f64> = self.dims.iter().map(|_| open_unit(&mut rng)).collect();
        match self.scheme {
            // Subset: a point's ξ comes from its chain, not its id (the runner applies
            // it through `draws_from_normals`; id-keyed evaluation is refused there).
            Scheme::Random | Scheme::Sobol | Scheme::Saltelli | Scheme::Subset => raw,
            Scheme::LatinHypercube => {
                let n = self.n_samples as f64;
                raw.iter()
                    .enumerate()
                    .map(|(k, v)| (self.strata[k].at(sample_id - 1) as f64 + v) / n)
                    .collect()
            }
        }
    }

    /// A Saltelli sample's place in its design: (base row from 0, kind), kind 0 for
    /// A, 1 for B and 2 + j for A with dimension j from B. `None` for other schemes
    /// and the nominal.
    pub fn saltelli_place(&self, sample_id: u64) -> Option<(u64, usize)> {
        if self.scheme != Scheme::Saltelli || sample_id == 0 {
            return None;
        }
        let block = self.dims.len() as u64 + 2;
        Some(((sample_id - 1) / block, ((sample_id - 1) % block) as usize))
    }

    /// The uniforms of a Saltelli sample: rows A and B from their own streams keyed
    /// by the base row, so every sample is the same whatever thread or shard draws it.
    fn saltelli_uniforms(&self, sample_id: u64) -> Vec<f64> {
        let Some((row, kind)) = self.saltelli_place(sample_id) else {
            return Vec::new();
        };
        let stream = |salt: u64| {
            let mut rng = sample_rng(splitmix(self.seed ^ salt), row + 1);
            self.dims
                .iter()
                .map(|_| open_unit(&mut rng))
                .collect::<Vec<f64>>()
        };
        let (a, b) = (stream(0x5A17_E111_A000_0001), stream(0x5A17_E111_B000_0002));
        match kind {
            0 => a,
            1 => b,
            k => {
                let mut x = a;
                x[k - 2] = b[k - 2];
                x
            }
        }
    }

    /// The draws of a sample: 0 is the nominal (no draws), 1..=N dispersed.
    pub fn draws(&self, sample_id: u64) -> Option<Vec<f64>> {
        if sample_id == 0 {
            return None;
        }
        let mut u = self.uniforms(sample_id);
        // Gaussian copula: z = L Φ⁻¹(u), u' = Φ(z).
        for (members, l) in &self.groups {
            let z: Vec<f64> = members.iter().map(|&k| norm_quantile(u[k])).collect();
            for (r, &k) in members.iter().enumerate() {
                let zr: f64 = (0..=r).map(|c| l[(r, c)] * z[c]).sum();
                u[k] = norm_cdf(zr).clamp(f64::MIN_POSITIVE, 1.0 - f64::EPSILON);
            }
        }
        Some(
            u.iter()
                .zip(&self.dims)
                .map(|(u, d)| d.dist.quantile(*u))
                .collect(),
        )
    }

    /// The draws at a point ξ of the sampler's standard-normal space (one coordinate
    /// per dimension, before the correlation): each correlated group's z = L ξ, then
    /// u = Φ(z) and the marginal quantile, as [`Sampler::draws`] maps Φ⁻¹ of its
    /// uniforms. Every draw lies within its distribution's bounds for any ξ.
    pub fn draws_from_normals(&self, xi: &[f64]) -> Vec<f64> {
        let clamp = |p: f64| p.clamp(f64::MIN_POSITIVE, 1.0 - f64::EPSILON);
        let mut u: Vec<f64> = xi.iter().map(|&x| clamp(norm_cdf(x))).collect();
        for (members, l) in &self.groups {
            for (r, &k) in members.iter().enumerate() {
                let zr: f64 = (0..=r).map(|c| l[(r, c)] * xi[members[c]]).sum();
                u[k] = clamp(norm_cdf(zr));
            }
        }
        u.iter()
            .zip(&self.dims)
            .map(|(u, d)| d.dist.quantile(*u))
            .collect()
    }

    /// A sample's point in the standard-normal space: Φ⁻¹ of its uniforms (the
    /// nominal, sample 0, is the origin).
    pub fn normals(&self, sample_id: u64) -> Vec<f64> {
        if sample_id == 0 {
            return vec![0.0; self.dims.len()];
        }
        self.uniforms(sample_id)
            .into_iter()
            .map(norm_quantile)
            .collect()
    }

    /// Applies recorded sample values (a samples-table row): scalar targets take the
    /// value itself, vector targets (`#draw` columns) re-apply the draw.
    pub fn apply_values(
        &self,
        nominal: &VehicleFile,
        source: &str,
        values: &[f64],
    ) -> Result<Vehicle, Rejection> {
        let mut def = nominal.clone();
        for (d, x) in self.dims.iter().zip(values) {
            for steps in &d.leaves {
                if let Some(slot) = defpath::number_at(&mut def, steps) {
                    *slot = if d.leaves.len() > 1 {
                        d.apply.apply(*slot, *x)
                    } else {
                        *x
                    };
                    if !slot.is_finite() {
                        return Err(not_finite(d, *slot));
                    }
                }
            }
        }
        Ok(Vehicle::new(def, source)?)
    }

    /// Applies a sample's draws to the nominal vehicle and re-validates it.
    pub fn apply(&self, nominal: &VehicleFile, source: &str, sample_id: u64) -> Applied {
        self.apply_draws(nominal, source, self.draws(sample_id), sample_id)
    }

    /// Applies `draws` (one per dimension; `None`: the nominal) as sample `sample_id`
    /// (its label in messages) and re-validates the vehicle.
    pub fn apply_draws(
        &self,
        nominal: &VehicleFile,
        source: &str,
        draws: Option<Vec<f64>>,
        sample_id: u64,
    ) -> Applied {
        let mut def = nominal.clone();
        let mut values = Vec::with_capacity(self.dims.len());
        let mut bad = None;
        for (k, d) in self.dims.iter().enumerate() {
            let mut first = None;
            for steps in &d.leaves {
                // Every leaf was checked to be a number of the definition at `new`.
                let Some(slot) = defpath::number_at(&mut def, steps) else {
                    continue;
                };
                if let Some(dr) = &draws {
                    *slot = d.apply.apply(*slot, dr[k]);
                }
                if !slot.is_finite() && bad.is_none() {
                    bad = Some(not_finite(d, *slot));
                }
                first.get_or_insert(*slot);
            }
            // A vector target (a mode-shape row, a matrix) records its draw; the
            // nominal sample records the identity draw.
            let recorded = if d.leaves.len() > 1 {
                match &draws {
                    Some(dr) => dr[k],
                    None => match d.apply {
                        Apply::Scale => 1.0,
                        Apply::Absolute => f64::NAN,
                        _ => 0.0,
                    },
                }
            } else {
                first.unwrap_or(f64::NAN)
            };
            values.push(recorded);
        }
        let vehicle = match bad {
            Some(e) => Err(e),
            None => Vehicle::new(def, format!("{source} (sample {sample_id})"))
                .map_err(Rejection::Invalid),
        };
        Applied { values, vehicle }
    }

    /// Column names of the samples table (one per dimension; vector targets, which
    /// record their draw, end in `#draw`).
    pub fn columns(&self) -> Vec<String> {
        self.dims
            .iter()
            .map(|d| {
                if d.leaves.len() > 1 {
                    format!("{}#draw", d.name)
                } else {
                    d.name.clone()
                }
            })
            .collect()
    }
}

/// The chains of a subset-simulation level of `per_level` points with conditional
/// probability `p0`: (p₀ N chains, 1/p₀ states each), or None unless p₀ ∈ (0, 0.5]
/// with 1/p₀ and p₀ N whole.
pub fn subset_chains(per_level: usize, p0: f64) -> Option<(usize, usize)> {
    if !(p0 > 0.0 && p0 <= 0.5) {
        return None;
    }
    let nc = (p0 * per_level as f64).round() as usize;
    let ns = (1.0 / p0).round() as usize;
    let whole =
        (nc as f64 - p0 * per_level as f64).abs() <= 1e-9 && (ns as f64 - 1.0 / p0).abs() <= 1e-9;
    (whole && nc > 0 && nc * ns == per_level).then_some((nc, ns))
}

/// Whether a Saltelli design of `dims` dimensions can be run as `samples` samples:
/// whole blocks of d + 2, and independent dispersions (else the field and reason).
fn saltelli_design(
    dims: usize,
    correlated: bool,
    n_samples: u64,
) -> Result<(), (&'static str, String)> {
    let block = dims as u64 + 2;
    if correlated {
        return Err((
            "correlations",
            "scheme = \"saltelli\" needs independent dispersions: with correlated ones a single dispersion's Sobol' index is not defined (the given-data first-order indices of `flexmc summary` work on any random study)".into(),
        ));
    }
    if !n_samples.is_multiple_of(block) {
        let below = n_samples / block * block;
        return Err((
            "samples",
            format!(
                "scheme = \"saltelli\" with {dims} dispersed dimensions runs blocks of d + 2 = {block} samples (A, B and A with each dimension from B): {n_samples} is not a multiple; take {} or {}",
                below.max(block),
                below + block
            ),
        ));
    }
    Ok(())
}

/// The scrambled Sobol' points of a sampler with `dims` dimensions and master `seed`.
fn sobol_points(dims: usize, seed: u64) -> Result<super::sobol::SobolPoints, String> {
    super::sobol::SobolPoints::new(dims, splitmix(seed ^ 0x50B0_1D1C_E5EE_D5A1)).ok_or_else(|| {
        format!(
            "sobol sampling holds at most {} dispersed parameters, the study has {dims}",
            super::sobol::MAX_DIMS
        )
    })
}

/// The error of a draw that is not a finite number (an infinite or undefined
/// distribution tail): the dispersed vehicle is refused.
fn not_finite(d: &Dim, x: f64) -> Rejection {
    Rejection::NotFinite {
        column: d.name.clone(),
        value: x,
    }
}
