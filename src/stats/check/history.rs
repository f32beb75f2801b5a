//! Requirements on a time-history channel: each sample's statistic of the channel
//! over its matching rows (`max_abs`, `max`, `min` folded row by row; `mean` summed
//! and divided at the end of the read).

use arrow_array::RecordBatch;

use super::{col_f64, col_str, col_u64, CheckError, Judge};

impl Judge<'_> {
    /// Rows of the time-history table: each channel requirement's statistic of its
    /// channel per sample, over the matching rows (`t_range_s` on `t_flight_s` when the
    /// table has it, else on `t`).
    pub(super) fn add_history(&mut self, b: &RecordBatch) -> Result<(), CheckError> {
        if !self.reqs.iter().any(|r| r.channel.is_some()) {
            return Ok(());
        }
        // Read once per batch, not once per requirement.
        let ids = col_u64(b, "sample_id")?;
        let conds = col_str(b, "condition")?;
        for (ri, r) in self.reqs.iter().enumerate() {
            let Some(ch) = &r.channel else { continue };
            // A table without the column (every sample of the chunk rejected).
            if b.column_by_name(ch).is_none() {
                continue;
            }
            // The statistic as a fold, chosen once (the metric was checked in `new`).
            let fold: fn(Option<f64>, f64) -> f64 = match r.metric.as_str() {
                "max_abs" => |w, v| w.map_or(v.abs(), |w| w.max(v.abs())),
                "max" => |w, v| w.map_or(v, |w| w.max(v)),
                _ => |w, v| w.map_or(v, |w| w.min(v)),
            };
            let vals = col_f64(b, ch)?;
            let times = match r.t_range_s {
                None => None,
                Some(_) if b.column_by_name("t_flight_s").is_some() => {
                    Some(col_f64(b, "t_flight_s")?)
                }
                Some(_) => Some(col_f64(b, "t")?),
            };
            let (worst, lacking) = (&mut self.worst[ri], &mut self.lacking[ri]);
            let extremes = &mut self.extremes[ri];
            // The mean over the output rows: for a saturation channel (1 at the
            // limit), the fraction of the time at the limit on the uniform output grid.
            let mean = r.metric == "mean";
            let means = &mut self.means[ri];
            let ge = r.comparator == crate::schema::study::Comparator::AtLeast;
            let read_t;
            let t_row = match &times {
                Some(t) => t,
                None => {
                    read_t = col_f64(b, "t")?;
                    &read_t
                }
            };
            for i in 0..ids.len() {
                if r.condition.as_ref().is_some_and(|c| *c != conds[i]) {
                    continue;
                }
                if let (Some([a, z]), Some(t)) = (r.t_range_s, &times) {
                    if !t[i].is_some_and(|t| t >= a && t <= z) {
                        continue;
                    }
                }
                if mean {
                    // A sample's mean is known only at its end (see `finish`).
                    if let Some(v) = vals[i].filter(|v| !v.is_nan()) {
                        let e = means
                            .entry(ids[i])
                            .or_insert_with(|| (0.0, 0, conds[i].clone()));
                        e.0 += v;
                        e.1 += 1;
                    }
                } else if let Some(v) = vals[i].filter(|v| !v.is_nan()) {
                    // The row's contribution to the statistic (|v| for max_abs).
                    let x = fold(None, v);
                    extremes.see(ge, ids[i], x, || (conds[i].clone(), None, None, t_row[i]));
                }
                if ids[i] == 0 {
                    continue;
                }
                let e = worst.entry(ids[i]).or_insert(None);
                let Some(v) = vals[i].filter(|v| !v.is_nan()) else {
                    lacking.insert(ids[i]);
                    continue;
                };
                if !mean {
                    *e = Some(fold(*e, v));
                }
            }
        }
        Ok(())
    }

    /// `mean` requirements: each sample's mean, known once every row is read, becomes
    /// its value (and the worst sample's and the nominal's).
    pub(super) fn settle_means(&mut self) {
        for ri in 0..self.reqs.len() {
            let ge = self.reqs[ri].comparator == crate::schema::study::Comparator::AtLeast;
            for (id, (sum, n, cond)) in std::mem::take(&mut self.means[ri]) {
                let m = sum / n as f64;
                if id != 0 {
                    self.worst[ri].insert(id, Some(m));
                }
                self.extremes[ri].see(ge, id, m, || (cond, None, None, None));
            }
        }
    }
}
