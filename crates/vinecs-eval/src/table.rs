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

    /// The row named `name`, if the table has it.
    pub fn row(&self, name: &str) -> Option<&QualityRow> {
        self.rows.iter().find(|r| r.name == name)
    }

    /// The links of [`expected_order`](Self::expected_order), each present row against the
    /// next present one (a row the table lacks is skipped), by Chamfer.
    pub fn order_links(&self) -> Vec<OrderLink> {
        let present: Vec<(&str, f64)> = self
            .expected_order
            .iter()
            .filter_map(|n| self.row(n).map(|r| (n.as_str(), r.chamfer_cm)))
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
        let bests = best_metrics(&self.rows);
        for r in &self.rows {
            s += &format!("| {} |", r.name.replace('|', "\\|"));
            s += &metric_cells(r, bests, self.rows.len() > 1);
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
            s += &format!("\n{} {}\n", self.order_heading(), order_verdict(&links));
        }
        s
    }

    /// "Expected order by Chamfer, worst first: a > b > c."
    fn order_heading(&self) -> String {
        format!(
            "Expected order by Chamfer, worst first: {}.",
            self.expected_order.join(" > ")
        )
    }

    /// Writes `<stem>.json` and `<stem>.md` next to each other (atomically), e.g.
    /// `write(Path::new("out/bench/quality"))`.
    pub fn write(&self, stem: &Path) -> Result<(), FileError> {
        write_pair(stem, &self.to_json(), &self.to_markdown())
    }
}

/// "Every link holds (n of n)." or "k of n links hold; reversed: a 0.823 ≤ b 0.855."
fn order_verdict(links: &[OrderLink]) -> String {
    let held = links.iter().filter(|l| l.holds).count();
    if held == links.len() {
        return format!("Every link holds ({held} of {held}).");
    }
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
    format!(
        "{held} of {} links hold; reversed: {}.",
        links.len(),
        broken.join("; ")
    )
}

/// The smallest finite Chamfer, M2S and S2M of `rows`.
fn best_metrics(rows: &[QualityRow]) -> [f64; 3] {
    let best = |f: fn(&QualityRow) -> f64| {
        rows.iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min)
    };
    [
        best(|r| r.chamfer_cm),
        best(|r| r.m2s_cm),
        best(|r| r.s2m_cm),
    ]
}

/// ` a | b | c |` for Chamfer, M2S and S2M to 3 decimals; with `bold`, whatever rounds to
/// the best value in bold, so ties in print are all bold.
fn metric_cells(r: &QualityRow, bests: [f64; 3], bold: bool) -> String {
    let mut s = String::new();
    for (v, b) in [r.chamfer_cm, r.m2s_cm, r.s2m_cm].into_iter().zip(bests) {
        let text = format!("{v:.3}");
        if bold && v.is_finite() && text == format!("{b:.3}") {
            s += &format!(" **{text}** |");
        } else {
            s += &format!(" {text} |");
        }
    }
    s
}

fn write_pair(stem: &Path, json: &serde_json::Value, markdown: &str) -> Result<(), FileError> {
    let json =
        serde_json::to_string_pretty(json).map_err(|e| FileError::invalid(stem, e.to_string()))?;
    write_bytes_atomic(&stem.with_extension("json"), json.as_bytes())?;
    write_bytes_atomic(&stem.with_extension("md"), markdown.as_bytes())
}

/// The same table trained on several seeds: each seed's Chamfer per row, the mean and
/// spread, Chamfer relative to reference rows, and the expected order on the mean and on
/// each seed (what `vinecs bench quality --seeds` writes).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SeedTables {
    /// The seeds, one per table.
    pub seeds: Vec<u64>,
    /// Each seed's table, in the order of `seeds`; the first one's rows and expected
    /// order set the display order.
    pub tables: Vec<QualityTable>,
    /// Rows the mean Chamfer of every other row is compared with, in per cent (the
    /// paper's targets are against `initial` and `static`); absent rows are skipped.
    pub compare_to: Vec<String>,
}

impl SeedTables {
    /// The row names in display order: the first table's, then any only later ones have.
    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for t in &self.tables {
            for r in &t.rows {
                if !names.contains(&r.name) {
                    names.push(r.name.clone());
                }
            }
        }
        names
    }

    /// `name`'s Chamfer on each seed, `None` where that seed lacks the row.
    fn chamfers(&self, name: &str) -> Vec<Option<f64>> {
        self.tables
            .iter()
            .map(|t| t.row(name).map(|r| r.chamfer_cm))
            .collect()
    }

    /// The mean over the seeds of every row that all of them have (each metric and the
    /// time averaged), with the first table's expected order.
    pub fn mean(&self) -> QualityTable {
        let n = self.tables.len() as f64;
        let rows = self
            .names()
            .into_iter()
            .filter_map(|name| {
                let rows: Option<Vec<&QualityRow>> =
                    self.tables.iter().map(|t| t.row(&name)).collect();
                let rows = rows.filter(|r| !r.is_empty())?;
                let avg = |f: fn(&QualityRow) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / n;
                let seconds: Option<Vec<f64>> = rows.iter().map(|r| r.seconds).collect();
                Some(QualityRow {
                    name,
                    chamfer_cm: avg(|r| r.chamfer_cm),
                    m2s_cm: avg(|r| r.m2s_cm),
                    s2m_cm: avg(|r| r.s2m_cm),
                    seconds: seconds.map(|s| s.iter().sum::<f64>() / n),
                })
            })
            .collect();
        QualityTable {
            rows,
            expected_order: self
                .tables
                .first()
                .map(|t| t.expected_order.clone())
                .unwrap_or_default(),
        }
    }

    /// `{"format":"vinecs-quality-seeds","version":1,"units":"cm","seeds":[…],
    /// "rows":[{"name","chamfer_cm":[per seed, null where missing],"spread_cm",
    /// "vs":{row: per cent}}],"mean":<the mean's table JSON>,"per_seed":[<table JSON>…]}`.
    pub fn to_json(&self) -> serde_json::Value {
        let mean = self.mean();
        let rows: Vec<serde_json::Value> = self
            .names()
            .iter()
            .map(|name| {
                let per_seed = self.chamfers(name);
                let mut v = serde_json::json!({ "name": name, "chamfer_cm": per_seed });
                if let Some(spread) = spread(&per_seed) {
                    v["spread_cm"] = serde_json::json!(spread);
                }
                let vs: serde_json::Map<_, _> = self
                    .relative(&mean, name)
                    .into_iter()
                    .map(|(r, p)| (r, serde_json::json!(p)))
                    .collect();
                if !vs.is_empty() {
                    v["vs"] = serde_json::Value::Object(vs);
                }
                v
            })
            .collect();
        serde_json::json!({
            "format": "vinecs-quality-seeds",
            "version": 1,
            "units": "cm",
            "seeds": self.seeds,
            "rows": rows,
            "mean": mean.to_json(),
            "per_seed": self.tables.iter().map(QualityTable::to_json).collect::<Vec<_>>(),
        })
    }

    /// `name`'s mean Chamfer against each reference row's, in per cent, for the rows of the
    /// mean other than the reference itself.
    fn relative(&self, mean: &QualityTable, name: &str) -> Vec<(String, f64)> {
        let Some(own) = mean.row(name) else {
            return Vec::new();
        };
        self.compare_to
            .iter()
            .filter(|r| r.as_str() != name)
            .filter_map(|r| {
                let base = mean.row(r)?.chamfer_cm;
                Some((r.clone(), 100.0 * (own.chamfer_cm / base - 1.0)))
            })
            .collect()
    }

    /// A Markdown table: a Chamfer column per seed, the mean Chamfer / M2S / S2M (best in
    /// bold), the spread between seeds, a column per reference row present, and the
    /// expected order checked on the mean and on each seed.
    pub fn to_markdown(&self) -> String {
        let mean = self.mean();
        let refs: Vec<&String> = self
            .compare_to
            .iter()
            .filter(|r| mean.row(r).is_some())
            .collect();
        let mut s = String::from("| Method |");
        for seed in &self.seeds {
            s += &format!(" seed {seed} |");
        }
        s += " mean Chamfer ↓ | M2S ↓ | S2M ↓ | spread |";
        for r in &refs {
            s += &format!(" vs {} |", r.replace('|', "\\|"));
        }
        s += "\n| --- |";
        s += &" ---: |".repeat(self.seeds.len() + 4 + refs.len());
        s.push('\n');
        let bests = best_metrics(&mean.rows);
        for name in self.names() {
            s += &format!("| {} |", name.replace('|', "\\|"));
            let per_seed = self.chamfers(&name);
            for c in &per_seed {
                s += &match c {
                    Some(c) => format!(" {c:.3} |"),
                    None => " – |".to_string(),
                };
            }
            match mean.row(&name) {
                Some(m) => s += &metric_cells(m, bests, mean.rows.len() > 1),
                None => s += " – | – | – |",
            }
            s += &match spread(&per_seed) {
                Some(d) => format!(" {d:.3} |"),
                None => " – |".to_string(),
            };
            let vs = self.relative(&mean, &name);
            for r in &refs {
                s += &match vs.iter().find(|(n, _)| n == *r).map(|(_, p)| p) {
                    Some(p) => format!(" {p:+.1} % |"),
                    None => " |".to_string(),
                };
            }
            s.push('\n');
        }
        let links = mean.order_links();
        if !links.is_empty() {
            s += &format!(
                "\n{}\n\n- On the mean: {}\n",
                mean.order_heading(),
                order_verdict(&links)
            );
            for (seed, t) in self.seeds.iter().zip(&self.tables) {
                let links = t.order_links();
                if !links.is_empty() {
                    s += &format!("- Seed {seed}: {}\n", order_verdict(&links));
                }
            }
        }
        s
    }

    /// Writes `<stem>.json` and `<stem>.md` (atomically).
    pub fn write(&self, stem: &Path) -> Result<(), FileError> {
        write_pair(stem, &self.to_json(), &self.to_markdown())
    }
}

/// The largest minus the smallest value, when at least two seeds have one.
fn spread(values: &[Option<f64>]) -> Option<f64> {
    let v: Vec<f64> = values.iter().flatten().copied().collect();
    (v.len() >= 2).then(|| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    })
}
