//! The gateway role: a sector's sensors, one target's radar, RF and EO reports published in
//! real time from `start_s` (the coastal nominal geometry, its times kept relative).

use crate::{Config, RoleError, Said};
use mesh::bus::Bus;

#[derive(Debug)]
pub struct Gateway {
    sector: String,
    /// Each report: when it is due (seconds since the process started), its modality and
    /// its line; the sent ones are gone.
    due: std::collections::VecDeque<(f64, &'static str, String)>,
}

impl Gateway {
    pub(crate) fn start(c: &Config) -> Result<Gateway, RoleError> {
        let t0 = c.clock_s + c.start_s;
        let reports = match (c.bearing_deg, &c.track) {
            (Some(b), track) => {
                let track = track
                    .clone()
                    .unwrap_or_else(|| format!("trk-{}-b{b}", c.sector));
                mesh::scale::burst_at(&track, b, t0)
            }
            (None, _) => {
                // The sector's own geometry: `s<k>` is the k-th sector of the scale study.
                let k: usize = c
                    .sector
                    .strip_prefix('s')
                    .and_then(|k| k.parse().ok())
                    .ok_or_else(|| {
                        RoleError::Config(format!(
                            "a gateway without `bearing_deg` reports for a sector named s<k>, not {:?}",
                            c.sector
                        ))
                    })?;
                mesh::scale::burst(k, c.target, t0)
            }
        };
        let mut due: Vec<_> = reports
            .into_iter()
            .filter(|(_, modality, _)| {
                c.modalities.is_empty() || c.modalities.iter().any(|m| m == modality)
            })
            .map(|(at, modality, line)| (c.start_s + (at - t0), modality, line))
            .collect();
        due.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(Gateway {
            sector: c.sector.clone(),
            due: due.into(),
        })
    }

    pub(crate) fn step<B: Bus>(&mut self, bus: &mut B, now_s: f64, said: &mut Vec<Said>) {
        while self.due.front().is_some_and(|(at, _, _)| *at <= now_s) {
            let Some((_, modality, line)) = self.due.pop_front() else {
                break;
            };
            let key = mesh::keys::sensor(&self.sector, modality);
            bus.put(&key, line.as_bytes());
            said.push(Said::Report { report: key });
        }
    }

    pub(crate) fn next_due(&self) -> Option<f64> {
        self.due.front().map(|(at, _, _)| *at)
    }
}
