//! Re-runs of chosen samples of a dataset with exactly their recorded draws.

use super::{analyze, study, Path, PathBuf, RunError, Sampler, Study};

/// One re-run sample at one flight condition.
#[derive(Debug)]
pub struct RerunCase {
    /// The sample id.
    pub id: u64,
    /// The flight condition's name.
    pub condition: String,
    /// The flight time, for a flight condition.
    pub t_s: Option<f64>,
    /// The margins analysis (when the study runs margins) and the time history (when
    /// it has a `[simulation]`: every channel at every output time, whatever the
    /// study keeps), or why the sample was rejected or failed.
    pub outcome: Result<
        (
            Option<crate::frequency::margins::MarginReport>,
            Option<crate::sim::simulate::TimeHistory>,
        ),
        String,
    >,
}

/// Re-runs chosen samples of a dataset with exactly their draws (same study, seed and
/// sample count, checked by the study hash).
/// `histories: false` skips the simulation (margins only, e.g. for the report). An
/// incomplete dataset is refused unless `allow_incomplete`.
pub fn rerun(
    dataset: &Path,
    study_override: Option<&Path>,
    ids: &[u64],
    histories: bool,
    allow_incomplete: bool,
) -> Result<Vec<RerunCase>, RunError> {
    rerun_at(
        dataset,
        study_override,
        ids,
        histories,
        allow_incomplete,
        None,
    )
}

/// [`rerun`] with a flight condition's times limited to `times` (when given; vehicle
/// conditions always run): the report's Nichols charts need one slice of a flight.
pub fn rerun_at(
    dataset: &Path,
    study_override: Option<&Path>,
    ids: &[u64],
    histories: bool,
    allow_incomplete: bool,
    times: Option<&[f64]>,
) -> Result<Vec<RerunCase>, RunError> {
    let ds = crate::dataset::integrity::Dataset::open(dataset, allow_incomplete)?;
    let m = ds.manifest.clone();
    let study = study_of(&m, study_override)?;
    let (at, grid) = study.analysis_settings();
    let dir = Path::new(&study.path).parent().unwrap_or(Path::new("."));
    // Full histories for debugging: every channel, every output time.
    let sim_def = study
        .definition()
        .simulation
        .clone()
        .filter(|_| histories)
        .map(|mut sd| {
            sd.keep.clear();
            sd.decimate = 1;
            sd
        });
    // One sampler per flight condition for all requested ids.
    let samplers = study
        .vehicles
        .iter()
        .map(|sc| {
            Sampler::new(
                &study.path,
                &sc.nominal,
                &study.definition().dispersions,
                &study.definition().correlations,
                m.samples,
                m.seed,
                study.definition().scheme,
            )
            .and_then(|s| s.with_replicates(&study.path, study.definition().replicates))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let flight_samplers = study
        .vehicles
        .iter()
        .map(|sc| crate::study::evaluate::flight_sampler(&study, sc, m.samples, m.seed))
        .collect::<Result<Vec<_>, _>>()?;
    // A subset dataset's points are chain states: their ξ is in the samples table.
    let points = match &m.subset {
        Some(_) => Some(subset_points(&ds, &samplers[0].columns(), ids)?),
        None => None,
    };
    let mut out = Vec::new();
    for &id in ids {
        // The nominal is the nominal vehicle in any dataset.
        let xi = points.as_ref().and_then(|p| p.get(&id)).filter(|_| id > 0);
        if id > m.samples || (points.is_some() && id > 0 && xi.is_none()) {
            return Err(RunError::NoSuchSample {
                id,
                samples: ds.sample_counts().1 - 1,
            });
        }
        for ((sc, s), fs) in study.vehicles.iter().zip(&samplers).zip(&flight_samplers) {
            if let (Some(ts), Some(t)) = (times, sc.t_s) {
                if !ts.contains(&t) {
                    continue;
                }
            }
            let cond = &sc.cond;
            let applied = match xi {
                Some(xi) => {
                    s.apply_draws(&sc.nominal, &sc.path, Some(s.draws_from_normals(xi)), id)
                }
                None => s.apply(&sc.nominal, &sc.path, id),
            }
            .vehicle
            .map_err(|e| e.to_string());
            let condition = sc.name.clone();
            let outcome = applied.and_then(|v| {
                let c = v.condition(*cond).map_err(|e| e.to_string())?;
                let margins = if study.definition().analysis.margins {
                    if c.control().is_none() {
                        return Err("no [control] section".to_string());
                    }
                    let mut r = analyze(&c, at, &grid).map_err(|e| e.to_string())?;
                    r.condition = condition.clone();
                    Some(r)
                } else {
                    None
                };
                let history = match (&sim_def, &sc.sim_flight, fs, sc.t_s) {
                    (Some(sd), Some(fl), Some(fs), _) => Some(
                        crate::study::evaluate::flight_history(
                            &study, fl, fs, &sc.path, sd, id, dir,
                        )
                        .map_err(|(_, e)| format!("simulation at {condition}: {e}"))?,
                    ),
                    (Some(sd), _, _, None) => Some(
                        crate::sim::simulate::Simulation::new(
                            &c,
                            sd,
                            &Default::default(),
                            &study.path,
                            dir,
                        )
                        .and_then(|sim| sim.run(&sd.integrator))
                        .map_err(|e| format!("simulation at {condition}: {e}"))?,
                    ),
                    _ => None,
                };
                Ok((margins, history))
            });
            out.push(RerunCase {
                id,
                condition,
                t_s: sc.t_s,
                outcome,
            });
        }
    }
    Ok(out)
}

/// ξ of the samples `ids` of a subset dataset, from its `<column>#sigma` columns.
/// The study a dataset was made from (its recorded path, or `study_override`),
/// refused when its text changed since the run.
fn study_of(
    m: &crate::dataset::manifest::Manifest,
    study_override: Option<&Path>,
) -> Result<Study, RunError> {
    let sp = match study_override {
        Some(p) => p.to_path_buf(),
        None => PathBuf::from(&m.study_path),
    };
    let study = Study::load(&sp)?;
    if study::text_hash(&study.text) == m.study_hash {
        return Ok(study);
    }
    // A run of the file with values set in memory (Python's `Study.with_values`)
    // recorded the file's text with `[[set]]` entries added: that text, at the file.
    if only_set_added(&study.text, &m.study_text) {
        return Ok(Study::from_text(&m.study_text, &sp)?);
    }
    Err(RunError::StudyChanged {
        path: sp.display().to_string(),
    })
}

/// Whether `recorded` is `file` with entries appended to its `[[set]]` array and
/// nothing else changed.
fn only_set_added(file: &str, recorded: &str) -> bool {
    let (Ok(mut f), Ok(mut r)) = (file.parse::<toml::Table>(), recorded.parse::<toml::Table>())
    else {
        return false;
    };
    let fs = f
        .remove("set")
        .and_then(|v| v.as_array().cloned())
        .unwrap_or_default();
    let rs = r
        .remove("set")
        .and_then(|v| v.as_array().cloned())
        .unwrap_or_default();
    f == r && rs.len() > fs.len() && rs[..fs.len()] == fs[..]
}

/// Chosen samples' draws in σ units of each dispersion's own distribution,
/// Φ⁻¹(F(draw)) (the nominal at 0), with the samples-table column of each: the
/// report's worst-sample table. A subset dataset's points come from their recorded ξ.
pub fn sigma_units(
    ds: &crate::dataset::integrity::Dataset,
    study_override: Option<&Path>,
    ids: &[u64],
) -> Result<(Vec<String>, std::collections::BTreeMap<u64, Vec<f64>>), RunError> {
    use crate::study::dist::norm_quantile;
    let m = &ds.manifest;
    let study = study_of(m, study_override)?;
    let def = study.definition();
    let Some(sc) = study.vehicles.first() else {
        return Ok((Vec::new(), Default::default()));
    };
    let sampler = Sampler::new(
        &study.path,
        &sc.nominal,
        &def.dispersions,
        &def.correlations,
        m.samples,
        m.seed,
        def.scheme,
    )
    .and_then(|s| s.with_replicates(&study.path, def.replicates))?;
    let columns = sampler.columns();
    let points = match &m.subset {
        Some(_) => Some(subset_points(ds, &columns, ids)?),
        None => None,
    };
    let mut out = std::collections::BTreeMap::new();
    for &id in ids {
        let draws = match (&points, id) {
            (_, 0) => None,
            (Some(p), _) => p.get(&id).map(|xi| sampler.draws_from_normals(xi)),
            (None, _) if id <= m.samples => sampler.draws(id),
            _ => None,
        };
        let z = match draws {
            Some(d) => d
                .iter()
                .zip(&sampler.dims)
                .map(|(x, dim)| norm_quantile(dim.dist.cdf(*x)))
                .collect(),
            None => vec![0.0; columns.len()],
        };
        out.insert(id, z);
    }
    Ok((columns, out))
}

fn subset_points(
    ds: &crate::dataset::integrity::Dataset,
    columns: &[String],
    ids: &[u64],
) -> Result<std::collections::BTreeMap<u64, Vec<f64>>, RunError> {
    use arrow_array::{Array, Float64Array, UInt64Array};
    let mut out = std::collections::BTreeMap::new();
    let bad = |what: String| {
        RunError::Integrity(crate::dataset::integrity::IntegrityError::Read {
            path: ds.dir.join("samples").display().to_string(),
            message: what,
        })
    };
    for b in ds.read_table("samples")? {
        let sid = b
            .column_by_name("sample_id")
            .and_then(|c| c.as_any().downcast_ref::<UInt64Array>().cloned())
            .ok_or_else(|| bad("no sample_id column".into()))?;
        let cols = columns
            .iter()
            .map(|c| {
                let name = format!("{c}#sigma");
                b.column_by_name(&name)
                    .and_then(|a| a.as_any().downcast_ref::<Float64Array>().cloned())
                    .ok_or_else(|| bad(format!("no {name} column of f64")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        for i in 0..b.num_rows() {
            let id = sid.value(i);
            if ids.contains(&id) {
                out.insert(id, cols.iter().map(|c| c.value(i)).collect());
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::only_set_added;

    const FILE: &str = "name = \"s\"\nsamples = 10\n";

    #[test]
    fn a_recorded_text_is_the_file_only_when_set_entries_were_appended() {
        let added = format!("{FILE}[[set]]\npath = \"base.mass_kg\"\nvalue = 2.0\n");
        assert!(only_set_added(FILE, &added));
        // Comments and layout do not matter; the order of the other keys neither.
        assert!(only_set_added(
            FILE,
            &format!(
                "# edited\nsamples = 10\nname = \"s\"\n{}",
                &added[FILE.len()..]
            )
        ));
        // Nothing added, another field changed, or the file's own entries changed.
        assert!(!only_set_added(FILE, FILE));
        assert!(!only_set_added(
            FILE,
            &added.replace("samples = 10", "samples = 11")
        ));
        let own = format!("{FILE}[[set]]\npath = \"base.mass_kg\"\nvalue = 1.0\n");
        let more = format!("{own}[[set]]\npath = \"base.mass_kg\"\nvalue = 3.0\n");
        assert!(only_set_added(&own, &more));
        assert!(!only_set_added(&own, &added));
        assert!(!only_set_added(FILE, "not toml ="));
    }
}
