//! `flexmc worst-case STUDY`: the worst combination of dispersions within a radius (in
//! σ of the sampler's standard-normal space) for one requirement, and its FORM design
//! point: the reliability index β and the first-order failure probability Φ(−β), with
//! each dispersion's share of β.

use std::path::PathBuf;

use anyhow::Result;

use flexmc::reliability::{
    study_worst_case, Coordinate, SearchSettings, StudyLimit, WorstCaseRecord,
};

/// The arguments of `flexmc worst-case`.
#[derive(clap::Args)]
pub struct Args {
    /// The study file.
    pub study: PathBuf,
    /// The requirement searched (default: the study's first).
    #[arg(long)]
    pub requirement: Option<String>,
    /// Radius of the search ball, σ.
    #[arg(long, default_value_t = 3.0)]
    pub radius: f64,
    /// Random starts in the ball (besides the nominal and the dataset's samples).
    #[arg(long, default_value_t = 4)]
    pub starts: usize,
    /// Seed of the random starts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Most evaluations per start.
    #[arg(long, default_value_t = 800)]
    pub evaluations: usize,
    /// Also start from the worst samples of this dataset of the study.
    #[arg(long)]
    pub from_dataset: Option<PathBuf>,
    /// Samples taken from `--from-dataset`.
    #[arg(long, default_value_t = 5)]
    pub worst: usize,
    /// Also write the result as JSON (what `flexmc report --worst-case` reads).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: Args) -> Result<bool> {
    anyhow::ensure!(
        args.radius.is_finite() && args.radius > 0.0,
        "--radius: must be a positive number of σ, got {}",
        args.radius
    );
    anyhow::ensure!(
        args.evaluations >= 10,
        "--evaluations: at least 10 per start"
    );
    let study = flexmc::Study::load(&args.study)?;
    let limit = StudyLimit::new(&study, args.requirement.as_deref())?;
    let starts = match &args.from_dataset {
        Some(d) => limit.dataset_starts(d, args.worst)?,
        None => Vec::new(),
    };
    let n_given = starts.len();
    let settings = SearchSettings {
        radius: args.radius,
        starts,
        random_starts: args.starts,
        seed: args.seed,
        evaluations_per_start: args.evaluations,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()?;
    let t0 = std::time::Instant::now();
    let w = pool.install(|| study_worst_case(&limit, &settings))?;
    let secs = t0.elapsed().as_secs_f64();
    out!(
        "worst case of '{}' ({}) within {}σ of {}: {} dispersed parameters, {} starts (nominal, {n_given} from the dataset, {} random), {} evaluations in {secs:.1} s",
        w.requirement,
        w.criterion,
        w.radius,
        study.path,
        limit.dims(),
        w.worst.per_start.len(),
        args.starts,
        w.worst.evaluations + w.design.as_ref().map_or(0, |d| d.evaluations)
    );
    let where_ = w.worst_at.as_ref().map_or(String::new(), |a| match a.t_s {
        Some(t) => format!(" at t = {t} s"),
        None => format!(" at {}", a.condition),
    });
    out!(
        "nominal value {}; worst value {}{where_} (slack {:+.6}); |xi| = {:.4} sigma{}",
        num(w.nominal_value),
        w.worst_value,
        w.worst.value,
        w.worst.norm,
        if w.worst.on_radius(w.radius) {
            " (on the radius)"
        } else {
            " (inside the radius)"
        }
    );
    out!(
        "re-evaluated at the reported draws by a fresh evaluator: {}",
        num(w.verified_value)
    );
    out!(
        "best value per start: {}{}",
        w.worst
            .per_start
            .iter()
            .zip(&w.worst.converged)
            .map(|(v, c)| format!("{v:+.4}{}", if *c { "" } else { "*" }))
            .collect::<Vec<_>>()
            .join(" "),
        if w.worst.converged.iter().all(|c| *c) {
            ""
        } else {
            "  (* used up its evaluations before converging: raise --evaluations)"
        }
    );
    print_coordinates(&w.coordinates);
    match &w.design {
        Some(p) => {
            out!(
                "design point (FORM): beta = {:.6}, P(fail) ~ Phi(-beta) = {:.4e} (limit state there {:+.2e}; {} evaluations){}",
                p.beta,
                p.pf,
                p.value,
                p.evaluations,
                if p.converged {
                    ""
                } else {
                    "; NOT converged (the evaluations ran out): beta is an upper bound, raise --evaluations"
                }
            );
            let mut order: Vec<usize> = (0..p.alpha.len()).collect();
            order.sort_by(|&a, &b| p.alpha[b].abs().total_cmp(&p.alpha[a].abs()));
            let width = w
                .design_coordinates
                .iter()
                .map(|c| c.name.len())
                .max()
                .unwrap_or(9);
            out!(
                "{:<width$} {:>9} {:>9} {:>14}",
                "parameter",
                "alpha",
                "sigma",
                "value"
            );
            for k in order {
                let c = &w.design_coordinates[k];
                out!(
                    "{:<width$} {:>+9.4} {:>+9.4} {:>14.6}",
                    c.name,
                    p.alpha[k],
                    c.sigma,
                    c.value
                );
            }
        }
        None => {
            out!("design point (FORM): no failure point reached within 8 sigma of every parameter")
        }
    }
    if let Some(p) = &args.json {
        let record = WorstCaseRecord::new(&w, &study.path, &study.text);
        super::write_atomic(p, record.to_json()?.as_bytes())?;
        eprintln!("wrote {}", p.display());
    }
    Ok(true)
}

fn num(v: Option<f64>) -> String {
    v.map_or("(no value)".into(), |v| format!("{v}"))
}

fn print_coordinates(cs: &[Coordinate]) {
    let width = cs.iter().map(|c| c.name.len()).max().unwrap_or(9).max(9);
    out!(
        "{:<width$} {:>9} {:>11} {:>14} {:>14}",
        "parameter",
        "sigma",
        "percentile",
        "draw",
        "value"
    );
    for c in cs {
        out!(
            "{:<width$} {:>+9.4} {:>11.6} {:>14.6} {:>14.6}",
            c.name,
            c.sigma,
            c.percentile,
            c.draw,
            c.value
        );
    }
}
