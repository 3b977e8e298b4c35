//! The comparison of two answers (hit or occlusion files) by the benchmark
//! protocol's agreement rule: the share that agrees, a breakdown of the
//! disagreements and the worst of them.

use super::rays::Answer;
use crate::error::{Error, Result};
use crate::math::Hit;
use std::fmt;

/// The relative tolerance on `t` of the agreement rule.
pub const T_TOLERANCE: f32 = 1e-4;

/// How two closest-hit answers to one ray relate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HitAgreement {
    /// Agree: both miss.
    BothMiss,
    /// Agree: both hit the same triangle.
    SameTriangle,
    /// Agree: different triangles, `t` within the tolerance.
    CloseT,
    /// Disagree: `a` hits, `b` misses.
    OnlyA,
    /// Disagree: `a` misses, `b` hits.
    OnlyB,
    /// Disagree: different triangles and `t` differs by more than the tolerance.
    DifferentT,
}

impl HitAgreement {
    /// Whether this class counts as agreement (`BothMiss`, `SameTriangle` or
    /// `CloseT`).
    pub fn agrees(self) -> bool {
        matches!(
            self,
            HitAgreement::BothMiss | HitAgreement::SameTriangle | HitAgreement::CloseT
        )
    }
}

/// The agreement rule for one ray: both miss, or the same triangle, or both
/// hit with `|ta - tb| <= 1e-4 * max(1, |ta|, |tb|)` (the larger `|t|`, so
/// that the rule is symmetric).
pub fn classify_hits(a: &Hit, b: &Hit) -> HitAgreement {
    match (a.is_hit(), b.is_hit()) {
        (false, false) => HitAgreement::BothMiss,
        (true, false) => HitAgreement::OnlyA,
        (false, true) => HitAgreement::OnlyB,
        (true, true) if a.prim == b.prim => HitAgreement::SameTriangle,
        (true, true) => {
            let scale = 1f32.max(a.t.abs()).max(b.t.abs());
            if (a.t - b.t).abs() <= T_TOLERANCE * scale {
                HitAgreement::CloseT
            } else {
                HitAgreement::DifferentT
            }
        }
    }
}

/// One disagreement: the ray, both answers and `|ta - tb|` (`+inf` when one
/// of them misses, or when either `t` is NaN).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HitDiff {
    /// The ray's index in the set.
    pub index: usize,
    /// Answer `a` (the first argument of [`compare_hits`]).
    pub a: Hit,
    /// Answer `b` (the second argument).
    pub b: Hit,
    /// `|ta - tb|`; `+inf` when one misses or either `t` is NaN.
    pub dt: f32,
}

/// How many disagreements [`compare_hits`] lists.
pub const WORST_LISTED: usize = 10;

/// The breakdown of two closest-hit answers by the agreement rule.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HitComparison {
    /// Rays compared (the length of each answer).
    pub rays: usize,
    /// Rays both answers miss.
    pub both_miss: usize,
    /// Rays both answers hit on the same triangle.
    pub same_triangle: usize,
    /// Rays hit on different triangles with `t` within the tolerance.
    pub close_t: usize,
    /// Rays `a` hits and `b` misses.
    pub only_a: usize,
    /// Rays `a` misses and `b` hits.
    pub only_b: usize,
    /// Rays hit on different triangles with `t` beyond the tolerance.
    pub different_t: usize,
    /// The worst disagreements, worst first: hit-vs-miss, then by `|dt|`
    /// descending; ties by ray index.
    pub worst: Vec<HitDiff>,
}

impl HitComparison {
    /// Rays that agree: `both_miss + same_triangle + close_t`.
    pub fn agree(&self) -> usize {
        self.both_miss + self.same_triangle + self.close_t
    }

    /// Rays that disagree: `only_a + only_b + different_t`.
    pub fn disagree(&self) -> usize {
        self.only_a + self.only_b + self.different_t
    }

    /// Hit-vs-miss disagreements.
    pub fn hit_miss(&self) -> usize {
        self.only_a + self.only_b
    }

    /// The share of rays that agree, in [0, 1] (1 for no rays).
    pub fn share(&self) -> f64 {
        if self.rays == 0 {
            1.0
        } else {
            self.agree() as f64 / self.rays as f64
        }
    }
}

fn sort_worst(v: &mut Vec<HitDiff>) {
    v.sort_by(|x, y| y.dt.total_cmp(&x.dt).then(x.index.cmp(&y.index)));
    v.truncate(WORST_LISTED);
}

/// Compare two closest-hit answers ray by ray. Different lengths are an error.
pub fn compare_hits(a: &[Hit], b: &[Hit]) -> Result<HitComparison> {
    if a.len() != b.len() {
        return Err(Error::invalid(format!(
            "cannot compare hit answers of different lengths: {} and {} rays",
            a.len(),
            b.len()
        )));
    }
    let mut c = HitComparison {
        rays: a.len(),
        ..Default::default()
    };
    let mut worst: Vec<HitDiff> = Vec::new();
    for (index, (ha, hb)) in a.iter().zip(b).enumerate() {
        let class = classify_hits(ha, hb);
        let dt = match class {
            HitAgreement::BothMiss => {
                c.both_miss += 1;
                continue;
            }
            HitAgreement::SameTriangle => {
                c.same_triangle += 1;
                continue;
            }
            HitAgreement::CloseT => {
                c.close_t += 1;
                continue;
            }
            HitAgreement::OnlyA => {
                c.only_a += 1;
                f32::INFINITY
            }
            HitAgreement::OnlyB => {
                c.only_b += 1;
                f32::INFINITY
            }
            HitAgreement::DifferentT => {
                c.different_t += 1;
                let d = (ha.t - hb.t).abs();
                if d.is_nan() { f32::INFINITY } else { d }
            }
        };
        worst.push(HitDiff {
            index,
            a: *ha,
            b: *hb,
            dt,
        });
        if worst.len() >= 4096 {
            sort_worst(&mut worst);
        }
    }
    sort_worst(&mut worst);
    c.worst = worst;
    Ok(c)
}

struct ShowHit<'a>(&'a Hit);

impl fmt::Display for ShowHit<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let h = self.0;
        if h.is_hit() {
            write!(f, "tri {} t={}", h.prim, h.t)
        } else {
            write!(f, "miss")
        }
    }
}

fn pct(x: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        100.0 * x as f64 / n as f64
    }
}

impl fmt::Display for HitComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.rays;
        writeln!(
            f,
            "{n} rays: {} agree ({:.4}%), {} disagree",
            self.agree(),
            100.0 * self.share(),
            self.disagree()
        )?;
        let rows = [
            ("both miss", self.both_miss),
            ("same triangle", self.same_triangle),
            ("other triangle, same t", self.close_t),
            ("a hits, b misses", self.only_a),
            ("a misses, b hits", self.only_b),
            ("both hit, t differs", self.different_t),
        ];
        for (name, k) in rows {
            writeln!(f, "  {name:<24}{k:>12}  {:>8.4}%", pct(k, n))?;
        }
        if !self.worst.is_empty() {
            writeln!(f, "  worst disagreements:")?;
            for d in &self.worst {
                writeln!(
                    f,
                    "    ray {:>9}: a {:<26} b {:<26} |dt| {:.3e}",
                    d.index,
                    ShowHit(&d.a).to_string(),
                    ShowHit(&d.b).to_string(),
                    d.dt
                )?;
            }
        }
        Ok(())
    }
}

/// How many differing rays [`compare_occl`] lists.
pub const FIRST_LISTED: usize = 10;

/// The breakdown of two occlusion answers.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OcclComparison {
    /// Rays compared (the length of each answer).
    pub rays: usize,
    /// Rays whose two answers are equal.
    pub agree: usize,
    /// `a` occluded, `b` not.
    pub only_a: usize,
    /// `b` occluded, `a` not.
    pub only_b: usize,
    /// The first differing ray indices.
    pub first: Vec<usize>,
}

impl OcclComparison {
    /// Rays whose answers differ: `only_a + only_b`.
    pub fn disagree(&self) -> usize {
        self.only_a + self.only_b
    }

    /// The share of rays that agree, in [0, 1] (1 for no rays).
    pub fn share(&self) -> f64 {
        if self.rays == 0 {
            1.0
        } else {
            self.agree as f64 / self.rays as f64
        }
    }
}

/// Compare two occlusion answers ray by ray. Different lengths are an error.
pub fn compare_occl(a: &[bool], b: &[bool]) -> Result<OcclComparison> {
    if a.len() != b.len() {
        return Err(Error::invalid(format!(
            "cannot compare occlusion answers of different lengths: {} and {} rays",
            a.len(),
            b.len()
        )));
    }
    let mut c = OcclComparison {
        rays: a.len(),
        ..Default::default()
    };
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        match (x, y) {
            (true, false) => c.only_a += 1,
            (false, true) => c.only_b += 1,
            _ => {
                c.agree += 1;
                continue;
            }
        }
        if c.first.len() < FIRST_LISTED {
            c.first.push(i);
        }
    }
    Ok(c)
}

impl fmt::Display for OcclComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.rays;
        writeln!(
            f,
            "{n} rays: {} agree ({:.4}%), {} disagree",
            self.agree,
            100.0 * self.share(),
            self.disagree()
        )?;
        writeln!(
            f,
            "  {:<24}{:>12}  {:>8.4}%",
            "a occluded, b not",
            self.only_a,
            pct(self.only_a, n)
        )?;
        writeln!(
            f,
            "  {:<24}{:>12}  {:>8.4}%",
            "b occluded, a not",
            self.only_b,
            pct(self.only_b, n)
        )?;
        if !self.first.is_empty() {
            let list: Vec<String> = self.first.iter().map(|i| i.to_string()).collect();
            writeln!(f, "  first differing rays: {}", list.join(", "))?;
        }
        Ok(())
    }
}

/// A comparison of two answers of the same kind.
#[derive(Clone, Debug, PartialEq)]
pub enum Comparison {
    /// A comparison of two closest-hit answers.
    Hits(HitComparison),
    /// A comparison of two occlusion answers.
    Occl(OcclComparison),
}

impl Comparison {
    /// The share of rays that agree, in [0, 1] (1 for no rays).
    pub fn share(&self) -> f64 {
        match self {
            Comparison::Hits(c) => c.share(),
            Comparison::Occl(c) => c.share(),
        }
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Comparison::Hits(c) => c.fmt(f),
            Comparison::Occl(c) => c.fmt(f),
        }
    }
}

/// Compare two answers; a hit answer against an occlusion answer is an error.
pub fn compare_answers(a: &Answer, b: &Answer) -> Result<Comparison> {
    match (a, b) {
        (Answer::Hits(a), Answer::Hits(b)) => compare_hits(a, b).map(Comparison::Hits),
        (Answer::Occl(a), Answer::Occl(b)) => compare_occl(a, b).map(Comparison::Occl),
        _ => Err(Error::invalid(
            "cannot compare a closest-hit answer with an occlusion answer",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::rays::tests::hit;

    #[test]
    fn agreement_rule() {
        use HitAgreement::*;
        assert_eq!(classify_hits(&Hit::MISS, &Hit::MISS), BothMiss);
        assert_eq!(classify_hits(&hit(1.0, 3), &hit(2.0, 3)), SameTriangle);
        assert_eq!(classify_hits(&hit(1.0, 3), &hit(1.00009, 4)), CloseT);
        assert_eq!(classify_hits(&hit(1.0, 3), &hit(1.0002, 4)), DifferentT);
        assert_eq!(classify_hits(&hit(100.0, 3), &hit(100.009, 4)), CloseT);
        assert_eq!(classify_hits(&hit(100.0, 3), &hit(100.02, 4)), DifferentT);
        assert_eq!(classify_hits(&hit(0.001, 3), &hit(0.00095, 4)), CloseT);
        assert_eq!(classify_hits(&hit(0.001, 3), &hit(0.00085, 4)), DifferentT);
        assert_eq!(classify_hits(&hit(1.0, 3), &Hit::MISS), OnlyA);
        assert_eq!(classify_hits(&Hit::MISS, &hit(1.0, 3)), OnlyB);
    }

    #[test]
    fn compare_breakdown_and_worst() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for i in 0..100u32 {
            a.push(hit(1.0, i));
            b.push(hit(1.0, i));
        }
        b[5] = Hit::MISS;
        a[6] = Hit::MISS;
        a[7] = Hit::MISS;
        b[7] = Hit::MISS;
        b[10] = hit(1.5, 99);
        b[11] = hit(3.0, 98);
        b[12] = hit(1.00001, 97);
        for (i, h) in b.iter_mut().enumerate().take(40).skip(20) {
            *h = hit(1.0 + 0.001 * i as f32, 1000);
        }
        let c = compare_hits(&a, &b).unwrap();
        assert_eq!(c.rays, 100);
        assert_eq!(c.both_miss, 1);
        assert_eq!(c.only_a, 1);
        assert_eq!(c.only_b, 1);
        assert_eq!(c.close_t, 1);
        assert_eq!(c.different_t, 22);
        assert_eq!(c.agree(), 76);
        assert!((c.share() - 0.76).abs() < 1e-12);
        assert_eq!(c.worst.len(), 10);
        let idx: Vec<usize> = c.worst.iter().map(|d| d.index).collect();
        assert_eq!(&idx[..4], &[5, 6, 11, 10]);
        assert_eq!(idx[4], 39);
        assert!(c.worst[0].dt.is_infinite());
        assert!((c.worst[2].dt - 2.0).abs() < 1e-6);
        let s = c.to_string();
        assert!(s.contains("76 agree") && s.contains("ray         5"), "{s}");
        assert!(compare_hits(&a, &b[..3]).is_err());
    }

    #[test]
    fn compare_occlusion() {
        let a = [true, false, true, true, false];
        let b = [true, true, false, true, false];
        let c = compare_occl(&a, &b).unwrap();
        assert_eq!((c.agree, c.only_a, c.only_b), (3, 1, 1));
        assert_eq!(c.first, vec![1, 2]);
        assert!(c.to_string().contains("first differing rays: 1, 2"));
        assert!(compare_occl(&a, &b[..2]).is_err());
    }
}
