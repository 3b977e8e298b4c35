//! Statistics and tables: the median, minimum and maximum of a series of
//! timings, and plain text (markdown) tables.

/// Median, minimum and maximum of a series of seconds.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Stats {
    /// The median (the mean of the middle two of an even count).
    pub median: f64,
    /// The smallest value.
    pub min: f64,
    /// The largest value.
    pub max: f64,
}

impl Stats {
    /// The statistics of a non-empty series.
    pub fn of(xs: &[f64]) -> Stats {
        assert!(!xs.is_empty(), "statistics of an empty series");
        let mut v = xs.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Stats {
            median,
            min: v[0],
            max: v[n - 1],
        }
    }
}

/// Time `f` once, in seconds (the tracer's own timer, re-exported here).
pub use crate::trace::driver::time;

/// A plain text table with right-aligned numeric columns.
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// An empty table with these column names.
    pub fn new<S: AsRef<str>>(header: &[S]) -> Self {
        Table {
            header: header.iter().map(|s| s.as_ref().to_string()).collect(),
            rows: Vec::new(),
        }
    }
    /// Add a row (cells past the header's width are left out).
    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }
    /// As a markdown table (which also reads well in a terminal).
    pub fn markdown(&self) -> String {
        let n = self.header.len();
        let mut w = vec![3usize; n];
        for r in std::iter::once(&self.header).chain(&self.rows) {
            for (i, c) in r.iter().enumerate().take(n) {
                w[i] = w[i].max(c.chars().count());
            }
        }
        let line = |r: &Vec<String>| {
            let cells: Vec<String> = (0..n)
                .map(|i| {
                    let c = r.get(i).map(String::as_str).unwrap_or("");
                    if i == 0 {
                        format!("{c:<w$}", w = w[i])
                    } else {
                        format!("{c:>w$}", w = w[i])
                    }
                })
                .collect();
            format!("| {} |", cells.join(" | "))
        };
        let mut s = line(&self.header);
        s.push('\n');
        let sep: Vec<String> = (0..n)
            .map(|i| {
                if i == 0 {
                    "-".repeat(w[i])
                } else {
                    format!("{}:", "-".repeat(w[i] - 1))
                }
            })
            .collect();
        s.push_str(&format!("| {} |\n", sep.join(" | ")));
        for r in &self.rows {
            s.push_str(&line(r));
            s.push('\n');
        }
        s
    }
}
