//! `flexmc simulate`: nonlinear time simulation of a vehicle (or a study's vehicle)
//! with its servo actuators and, when it has one, its flight control system closed; one
//! Parquet row per output time. On a flight definition: frozen at `--t`, or
//! time-varying over `--from`..`--to` (every parameter following the flight time).

use std::path::PathBuf;

use anyhow::{Context, Result};

use flexmc::model::vehicle;

use super::*;

/// The arguments of `flexmc simulate`.
#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Vehicle file, a study file (its first flight condition unless --condition), or a
    /// flight definition (with --t, or --from and --to).
    pub target: PathBuf,
    /// Flight time at which a time-varying simulation of a flight starts, s.
    #[arg(long, conflicts_with = "t_s", allow_negative_numbers = true)]
    pub from: Option<f64>,
    /// Flight time at which it ends, s (or give --duration).
    #[arg(
        long,
        requires = "from",
        conflicts_with = "duration",
        allow_negative_numbers = true
    )]
    pub to: Option<f64>,
    /// Spacing of the knot times at which the time-varying system is built (plus every
    /// breakpoint of the flight's tables), s.
    /// (default 0.1, or the --sim file's param_dt_s).
    #[arg(long, requires = "from", allow_negative_numbers = true)]
    pub param_dt: Option<f64>,
    #[arg(long)]
    pub condition: Option<String>,
    /// Simulation definition (TOML, the [simulation] schema); flags override it.
    #[arg(long)]
    pub sim: Option<PathBuf>,
    /// Simulated time, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// RK4 step, s (default 0.001).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Output spacing, s (default 0.01).
    #[arg(long)]
    pub output_dt: Option<f64>,
    /// Adaptive Dormand-Prince 5(4) instead of RK4.
    #[arg(long)]
    pub adaptive: bool,
    #[arg(long, requires = "adaptive")]
    pub rtol: Option<f64>,
    #[arg(long, requires = "adaptive")]
    pub atol: Option<f64>,
    /// Largest adaptive step, s.
    #[arg(long, requires = "adaptive")]
    pub max_step: Option<f64>,
    /// Command profile TYPE:key=value,..., e.g.
    /// wavelet:actuator=engine_pitch,amp_rad=0.001745,freq_hz=2,cycles=3 (repeatable).
    #[arg(long = "input")]
    pub inputs: Vec<String>,
    /// Initial value NAME=VALUE, e.g. p_rad_s=1 or pitch_rad=0.01 (repeatable).
    #[arg(long = "init")]
    pub init: Vec<String>,
    /// 1-cosine gust amp_m_s=..,length_s=..[,t0_s=..][,direction=[0,0,1]].
    #[arg(long)]
    pub gust: Option<String>,
    /// Wind table (CSV or Parquet): first column t, t_flight_s or altitude_m, then any
    /// of wind_x_m_s, wind_y_m_s, wind_z_m_s (trajectory frame, added to the gust), or
    /// wind_speed_m_s and wind_from_deg (a horizontal wind and the direction it blows
    /// from, clockwise from north).
    #[arg(long)]
    pub wind: Option<PathBuf>,
    /// For a wind by speed and direction: the velocity's heading, deg clockwise from
    /// north (with --wind-flight-path-deg; default the flight trajectory's
    /// heading_deg column).
    #[arg(long, requires = "wind")]
    pub wind_heading_deg: Option<f64>,
    /// For a wind by speed and direction: the velocity's flight-path angle above the
    /// horizon, deg (default the flight trajectory's flight_path_deg column).
    #[arg(long, requires = "wind")]
    pub wind_flight_path_deg: Option<f64>,
    /// Do not close the flight-control loops (servos still follow the inputs).
    #[arg(long)]
    pub open_loop: bool,
    /// Only these channels (t always comes first).
    #[arg(long, value_delimiter = ',')]
    pub keep: Option<Vec<String>>,
    /// Write every n-th output row.
    #[arg(long)]
    pub decimate: Option<usize>,
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub model: super::ModelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let (mut def, base) = sim_def(&args)?;
    let Args {
        target,
        from,
        param_dt,
        condition,
        sim,
        out,
        model,
        ..
    } = args;
    use flexmc::sim::simulate as sm;
    let source = sim
        .as_ref()
        .map_or("command line".to_string(), |p| p.display().to_string());
    let is_flight = flexmc::model::flight::is_flight_file(&target);
    let t0 = std::time::Instant::now();
    let (th, what) = if let Some(start) = from {
        anyhow::ensure!(
            is_flight,
            "--from is for flight definitions; {} is not one",
            target.display()
        );
        anyhow::ensure!(condition.is_none(), "a flight has no --condition");
        let flight = flexmc::model::flight::Flight::load(&target)?;
        def.start_s = Some(start);
        if let Some(p) = param_dt {
            def.param_dt_s = Some(p);
        }
        let th =
            flexmc::sim::varying::simulate_flight(&flight, model.fidelity, &def, &source, &base)?;
        let what = format!(
            "{} from {start} s to {} s",
            flight.name,
            start + def.duration_s
        );
        (th, what)
    } else {
        let (v, k) = if is_flight {
            anyhow::ensure!(condition.is_none(), "a flight has no --condition");
            (model.load(&target)?, 0)
        } else {
            let (v, k) = load_vehicle_or_study(&target, condition.as_deref())?;
            (model.apply(v), k)
        };
        let c = v.condition(k)?;
        let th = sm::simulate(&c, &def, &source, &base)?;
        let what = format!("{} / {}", v.name(), c.name());
        (th, what)
    };
    let wall = t0.elapsed().as_secs_f64();
    let mut table = flexmc::dataset::tables::time_history_table(&th);
    flexmc::dataset::table::stamp(&mut table);
    table.write(&out)?;
    out!(
            "{}: {:.3} s simulated in {:.3} s wall ({} steps, {} rejected, {} evaluations); {} rows x {} channels -> {}",
            what,
            def.duration_s,
            wall,
            th.stats.steps,
            th.stats.rejected,
            th.stats.evaluations,
            th.n_rows(),
            th.names.len(),
            out.display()
        );
    Ok(())
}

/// The simulation definition: the `--sim` file (or the defaults for the duration),
/// then every option given on the command line over it; and the directory its relative
/// paths start from.
fn sim_def(a: &Args) -> Result<(flexmc::sim::simulate::SimDef, PathBuf)> {
    use flexmc::sim::simulate::{IntegratorDef, SimDef};
    let (mut def, base) = match &a.sim {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let def: SimDef = vehicle::parse_toml_as(&text, &p.display().to_string())?;
            (
                def,
                p.parent()
                    .unwrap_or(std::path::Path::new("."))
                    .to_path_buf(),
            )
        }
        None => (
            SimDef::new(match (a.from, a.to) {
                (Some(a), Some(b)) => b - a,
                _ => a
                    .duration
                    .context("--duration is required (or give --sim FILE, or --from and --to)")?,
            }),
            PathBuf::from("."),
        ),
    };
    if let Some(d) = a.duration {
        def.duration_s = d;
    }
    if let Some(d) = a.output_dt {
        def.output_dt_s = d;
    }
    anyhow::ensure!(
        !(a.adaptive && a.dt.is_some()),
        "--dt is the RK4 step; it cannot go with --adaptive"
    );
    if let Some(d) = a.dt {
        def.integrator = IntegratorDef::Rk4 { dt_s: d };
    }
    if a.adaptive {
        def.integrator = IntegratorDef::Dopri5 {
            rtol: a.rtol.unwrap_or(1e-8),
            atol: a.atol.unwrap_or(1e-10),
            max_step_s: a.max_step.unwrap_or(0.0),
        };
    }
    for s in &a.inputs {
        def.inputs.push(
            flexmc::schema::simulation::input_from_spec(s)
                .map_err(|e| anyhow::anyhow!("--input {e}"))?,
        );
    }
    for s in &a.init {
        let (k, v) = s
            .split_once('=')
            .with_context(|| format!("--init '{s}': expected NAME=VALUE"))?;
        let v: f64 = v
            .trim()
            .parse()
            .with_context(|| format!("--init '{s}': '{}' is not a number", v.trim()))?;
        def.initial.insert(k.trim().to_string(), v);
    }
    if let Some(g) = &a.gust {
        def.gust = Some(
            flexmc::schema::simulation::gust_from_spec(g)
                .map_err(|e| anyhow::anyhow!("--gust {e}"))?,
        );
    }
    if let Some(w) = &a.wind {
        // Relative a.to the working directory, as every other path on the command line.
        let abs = std::env::current_dir()
            .context("the working directory")?
            .join(w);
        def.wind = Some(flexmc::schema::simulation::WindDef {
            file: abs.display().to_string(),
            heading_deg: a.wind_heading_deg,
            flight_path_deg: a.wind_flight_path_deg,
        });
    }
    if a.open_loop {
        def.closed_loop = Some(false);
    }
    if let Some(k) = &a.keep {
        def.keep = k.clone();
    }
    if let Some(d) = a.decimate {
        def.decimate = d;
    }
    if let (Some(a), Some(b)) = (a.from, a.to) {
        anyhow::ensure!(
            b > a,
            "--to {b} s is not after --from {a} s: the simulation runs forward in flight time"
        );
        def.duration_s = b - a;
    }
    Ok((def, base))
}
