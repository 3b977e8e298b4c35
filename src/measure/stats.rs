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

/// The `p`-quantile (`0 <= p <= 1`) of a non-empty series, linearly
/// interpolated between the order statistics.
pub fn quantile(xs: &[f64], p: f64) -> f64 {
    assert!(!xs.is_empty(), "quantile of an empty series");
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let x = p.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x.fract());
    v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
}

/// The median and the interquartile band (first and third quartile) of a
/// series: how a per-pass ratio is reported.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Band {
    /// The median.
    pub median: f64,
    /// The first quartile.
    pub q1: f64,
    /// The third quartile.
    pub q3: f64,
}

impl Band {
    /// The band of a non-empty series.
    pub fn of(xs: &[f64]) -> Band {
        Band {
            median: quantile(xs, 0.5),
            q1: quantile(xs, 0.25),
            q3: quantile(xs, 0.75),
        }
    }

    /// `median [q1, q3]` with two decimals.
    pub fn cell(&self) -> String {
        format!("{:.2} [{:.2}, {:.2}]", self.median, self.q1, self.q3)
    }
}

#[cfg(test)]
mod band_tests {
    use super::*;

    #[test]
    fn quartiles_interpolate() {
        let b = Band::of(&[4.0, 1.0, 3.0, 2.0, 5.0]);
        assert_eq!(
            b,
            Band {
                median: 3.0,
                q1: 2.0,
                q3: 4.0
            }
        );
        let b = Band::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!((b.median, b.q1, b.q3), (2.5, 1.75, 3.25));
        assert_eq!(quantile(&[7.0], 0.9), 7.0);
        assert_eq!(b.cell(), "2.50 [1.75, 3.25]");
    }
}
