//! Reading recordings and comparing a run against a golden recording.

use std::collections::BTreeMap;

/// One recorded message.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub log_time_ns: u64,
    pub data: serde_json::Value,
}

/// A recording read back: channels by topic, with their schema name, in log order.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    pub channels: BTreeMap<String, (String, Vec<Message>)>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

impl Recording {
    /// Parses an MCAP file's bytes.
    pub fn from_mcap(bytes: &[u8]) -> Result<Recording, String> {
        let mut rec = Recording::default();
        let stream = mcap::MessageStream::new(bytes).map_err(|e| format!("not a readable MCAP file: {e}"))?;
        for m in stream {
            let m = m.map_err(|e| format!("corrupt MCAP message: {e}"))?;
            let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            let data: serde_json::Value =
                serde_json::from_slice(&m.data).map_err(|e| format!("channel {}: message is not JSON: {e}", m.channel.topic))?;
            // Bare messages (`Signal::bare_message`) are wrapped here like all others.
            let data =
                if m.channel.metadata.get("message").is_some_and(|v| v == "bare") { serde_json::json!({ "value": data }) } else { data };
            rec.channels
                .entry(m.channel.topic.clone())
                .or_insert_with(|| (schema, Vec::new()))
                .1
                .push(Message { log_time_ns: m.log_time, data });
        }
        // Metadata records (the resolved graph).
        if let Ok(summary) = mcap::Summary::read(bytes)
            && let Some(summary) = summary
        {
            for idx in &summary.metadata_indexes {
                if let Ok(md) = mcap::read::metadata(bytes, idx) {
                    rec.metadata.insert(md.name.clone(), md.metadata.into_iter().collect());
                }
            }
        }
        Ok(rec)
    }

    /// Values of one channel as `(time_s, value)`, where `value` is the message's `value`.
    pub fn series(&self, topic: &str) -> Option<Vec<(f64, &serde_json::Value)>> {
        self.channels.get(topic).map(|(_, ms)| ms.iter().map(|m| (m.log_time_ns as f64 * 1e-9, &m.data["value"])).collect())
    }

    /// The scalar series of a channel carrying numbers.
    pub fn scalars(&self, topic: &str) -> Option<Vec<(f64, f64)>> {
        self.series(topic).map(|s| s.into_iter().filter_map(|(t, v)| v.as_f64().map(|x| (t, x))).collect())
    }
}

/// The first difference between two recordings.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    pub topic: String,
    pub time_s: Option<f64>,
    /// JSON path inside the message (`value[3]`, `value.force[2]`).
    pub path: String,
    pub expected: String,
    pub found: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.time_s {
            Some(t) => write!(f, "channel {} at t = {t:.6} s, {}: expected {}, found {}", self.topic, self.path, self.expected, self.found),
            None => write!(f, "channel {}: expected {}, found {}", self.topic, self.expected, self.found),
        }
    }
}

fn cmp_json(path: &mut String, a: &serde_json::Value, b: &serde_json::Value, tol: f64) -> Option<(String, String, String)> {
    use serde_json::Value as J;
    match (a, b) {
        (J::Number(x), J::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
            let ok = x == y || (x - y).abs() <= tol * (1.0f64).max(x.abs().max(y.abs())) && tol > 0.0;
            (!ok).then(|| (path.clone(), format!("{x}"), format!("{y}")))
        }
        (J::Array(xs), J::Array(ys)) => {
            if xs.len() != ys.len() {
                return Some((path.clone(), format!("{} elements", xs.len()), format!("{} elements", ys.len())));
            }
            for (i, (x, y)) in xs.iter().zip(ys).enumerate() {
                let n = path.len();
                path.push_str(&format!("[{i}]"));
                if let Some(d) = cmp_json(path, x, y, tol) {
                    return Some(d);
                }
                path.truncate(n);
            }
            None
        }
        (J::Object(xs), J::Object(ys)) => {
            for (k, x) in xs {
                let n = path.len();
                path.push('.');
                path.push_str(k);
                let d = match ys.get(k) {
                    Some(y) => cmp_json(path, x, y, tol),
                    None => Some((path.clone(), x.to_string(), "no such field".into())),
                };
                if d.is_some() {
                    return d;
                }
                path.truncate(n);
            }
            ys.keys().find(|k| !xs.contains_key(*k)).map(|k| (format!("{path}.{k}"), "no such field".into(), ys[k].to_string()))
        }
        _ => (a != b).then(|| (path.clone(), a.to_string(), b.to_string())),
    }
}

/// Compares `found` against `golden`: channels, message counts, times and values (numbers
/// within the relative-or-absolute tolerance `tol`, everything else exactly). Returns the
/// first mismatch in (time, topic) order.
pub fn compare(golden: &Recording, found: &Recording, tol: f64) -> Option<Mismatch> {
    for t in golden.channels.keys() {
        if !found.channels.contains_key(t) {
            return Some(Mismatch {
                topic: t.clone(),
                time_s: None,
                path: String::new(),
                expected: "the channel".into(),
                found: "no such channel in the new run".into(),
            });
        }
    }
    for t in found.channels.keys() {
        if !golden.channels.contains_key(t) {
            return Some(Mismatch {
                topic: t.clone(),
                time_s: None,
                path: String::new(),
                expected: "no such channel (not in the golden recording)".into(),
                found: "a new channel".into(),
            });
        }
    }
    let mut first: Option<Mismatch> = None;
    for (topic, (gs, gm)) in &golden.channels {
        let (fs, fm) = &found.channels[topic];
        if gs != fs {
            return Some(Mismatch {
                topic: topic.clone(),
                time_s: None,
                path: String::new(),
                expected: format!("type {gs}"),
                found: format!("type {fs}"),
            });
        }
        let mut d = None;
        for (i, g) in gm.iter().enumerate() {
            let Some(f) = fm.get(i) else {
                d = Some(Mismatch {
                    topic: topic.clone(),
                    time_s: Some(g.log_time_ns as f64 * 1e-9),
                    path: String::new(),
                    expected: format!("{} messages", gm.len()),
                    found: format!("{} messages", fm.len()),
                });
                break;
            };
            if f.log_time_ns != g.log_time_ns {
                d = Some(Mismatch {
                    topic: topic.clone(),
                    time_s: Some(g.log_time_ns as f64 * 1e-9),
                    path: format!("message {i} time"),
                    expected: format!("{} ns", g.log_time_ns),
                    found: format!("{} ns", f.log_time_ns),
                });
                break;
            }
            let mut path = String::new();
            if let Some((p, e, x)) = cmp_json(&mut path, &g.data, &f.data, tol) {
                d = Some(Mismatch {
                    topic: topic.clone(),
                    time_s: Some(g.log_time_ns as f64 * 1e-9),
                    path: p.trim_start_matches('.').to_string(),
                    expected: e,
                    found: x,
                });
                break;
            }
        }
        if d.is_none() && fm.len() > gm.len() {
            let t = fm[gm.len()].log_time_ns as f64 * 1e-9;
            d = Some(Mismatch {
                topic: topic.clone(),
                time_s: Some(t),
                path: String::new(),
                expected: format!("{} messages", gm.len()),
                found: format!("{} messages", fm.len()),
            });
        }
        if let Some(d) = d {
            let earlier = match (&first, d.time_s) {
                (None, _) => true,
                (Some(f), Some(t)) => f.time_s.is_none_or(|ft| t < ft),
                _ => false,
            };
            if earlier {
                first = Some(d);
            }
        }
    }
    first
}
