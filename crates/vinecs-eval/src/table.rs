//! Quality tables like the paper's Tables 1–3: one row per method, Chamfer / M2S /
//! S2M in centimetres (lower is better), optionally the time it took.

use crate::metrics::{SequenceMetrics, SurfaceMetrics};
use serde::{Deserialize, Serialize};
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::write_bytes_atomic;

/// One method's averaged metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QualityRow {
    /// The method, e.g. `Initial weights` or `Ours`.
    pub name: String,
    /// Mean Chamfer distance, cm.
    pub chamfer_cm: f64,
    /// Mean M2S, cm.
    pub m2s_cm: f64,
    /// Mean S2M, cm.
    pub s2m_cm: f64,
    /// Wall time of the method (training or posing, as the table says), when measured.
    pub seconds: Option<f64>,
}

impl QualityRow {
    /// A row from averaged metrics.
    pub fn from_metrics(name: impl Into<String>, m: &SurfaceMetrics, seconds: Option<f64>) -> Self {
        QualityRow {
            name: name.into(),
            chamfer_cm: m.chamfer_cm,
            m2s_cm: m.m2s_cm,
            s2m_cm: m.s2m_cm,
            seconds,
        }
    }

    /// A row from a sequence's mean.
    pub fn from_sequence(
        name: impl Into<String>,
        s: &SequenceMetrics,
        seconds: Option<f64>,
    ) -> Self {
        Self::from_metrics(name, &s.mean, seconds)
    }
}

/// A table of methods.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QualityTable {
    /// Rows in display order.
    pub rows: Vec<QualityRow>,
    /// Row names in the order their Chamfer should fall, worst first (the paper's Table 3:
    /// initial > static > …); the outputs check it link by link. Empty: no check.
    #[serde(default)]
    pub expected_order: Vec<String>,
}

/// One link of [`QualityTable::expected_order`] between two rows the table has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderLink {
    /// The row expected to be worse (larger Chamfer).
    pub above: String,
    /// The row expected to be better.
    pub below: String,
    /// `above`'s Chamfer, cm.
    pub above_chamfer_cm: f64,
    /// `below`'s Chamfer, cm.
    pub below_chamfer_cm: f64,
    /// Whether `below` is strictly better than `above`.
    pub holds: bool,
}

impl QualityTable {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a row.
    pub fn push(&mut self, row: QualityRow) {
        self.rows.push(row);
    }

    /// The links of [`expected_order`](Self::expected_order), each present row against the
    /// next present one (a row the table lacks is skipped), by Chamfer.
    pub fn order_links(&self) -> Vec<OrderLink> {
        let chamfer = |name: &str| {
            self.rows
                .iter()
                .find(|r| r.name == name)
                .map(|r| r.chamfer_cm)
        };
        let present: Vec<(&str, f64)> = self
            .expected_order
            .iter()
            .filter_map(|n| chamfer(n).map(|c| (n.as_str(), c)))
            .collect();
        present
            .windows(2)
            .map(|w| OrderLink {
                above: w[0].0.to_string(),
                below: w[1].0.to_string(),
                above_chamfer_cm: w[0].1,
                below_chamfer_cm: w[1].1,
                holds: w[1].1 < w[0].1,
            })
            .collect()
    }

    /// `{"format":"vinecs-quality","version":1,"units":"cm","rows":[...]}`, with
    /// `"expected_order"` and its `"order"` links when an order is set.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "format": "vinecs-quality",
            "version": 1,
            "units": "cm",
            "rows": self.rows,
        });
        if !self.expected_order.is_empty() {
            v["expected_order"] = serde_json::json!(self.expected_order);
            v["order"] = serde_json::json!(self.order_links());
        }
        v
    }

    /// A Markdown table, numbers to 3 decimals as in the paper, the best (smallest
    /// finite) value of each metric column in bold; a time column only when some
    /// row has a time.
    pub fn to_markdown(&self) -> String {
        let with_time = self.rows.iter().any(|r| r.seconds.is_some());
        let mut s = String::from("| Method | Chamfer ↓ | M2S ↓ | S2M ↓ |");
        s += if with_time { " Time (s) |\n" } else { "\n" };
        s += "| --- | ---: | ---: | ---: |";
        s += if with_time { " ---: |\n" } else { "\n" };
        let best = |f: fn(&QualityRow) -> f64| {
            self.rows
                .iter()
                .map(f)
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min)
        };
        let bests = [
            best(|r| r.chamfer_cm),
            best(|r| r.m2s_cm),
            best(|r| r.s2m_cm),
        ];
        for r in &self.rows {
            s += &format!("| {} |", r.name.replace('|', "\\|"));
            for (v, b) in [r.chamfer_cm, r.m2s_cm, r.s2m_cm].into_iter().zip(bests) {
                let text = format!("{v:.3}");
                // Bold whatever rounds to the best, so ties in print are all bold.
                if v.is_finite() && text == format!("{b:.3}") && self.rows.len() > 1 {
                    s += &format!(" **{text}** |");
                } else {
                    s += &format!(" {text} |");
                }
            }
            if with_time {
                match r.seconds {
                    Some(t) => s += &format!(" {t:.2} |"),
                    None => s += " – |",
                }
            }
            s.push('\n');
        }
        let links = self.order_links();
        if !links.is_empty() {
            let held = links.iter().filter(|l| l.holds).count();
            let order: Vec<&str> = self.expected_order.iter().map(String::as_str).collect();
            s += &format!(
                "\nExpected order by Chamfer, worst first: {}. ",
                order.join(" > ")
            );
            if held == links.len() {
                s += &format!("Every link holds ({held} of {held}).\n");
            } else {
                let broken: Vec<String> = links
                    .iter()
                    .filter(|l| !l.holds)
                    .map(|l| {
                        format!(
                            "{} {:.3} ≤ {} {:.3}",
                            l.above, l.above_chamfer_cm, l.below, l.below_chamfer_cm
                        )
                    })
                    .collect();
                s += &format!(
                    "{held} of {} links hold; reversed: {}.\n",
                    links.len(),
                    broken.join("; ")
                );
            }
        }
        s
    }

    /// Writes `<stem>.json` and `<stem>.md` next to each other (atomically), e.g.
    /// `write(Path::new("out/bench/quality"))`.
    pub fn write(&self, stem: &Path) -> Result<(), FileError> {
        let json = serde_json::to_string_pretty(&self.to_json())
            .map_err(|e| FileError::invalid(stem, e.to_string()))?;
        write_bytes_atomic(&stem.with_extension("json"), json.as_bytes())?;
        write_bytes_atomic(&stem.with_extension("md"), self.to_markdown().as_bytes())
    }
}
