//! Single-factor analysis of variance, as in the paper's Table I: group
//! summaries (count, sum, average, variance), the between- and within-group sums of
//! squares, F, its p-value and the critical F at a significance level.
//!
//! The F distribution's CDF is the regularised incomplete beta function, computed here
//! (continued fraction, Lentz's method; log-gamma by Lanczos); the critical value is its
//! inverse by bisection. Pure: numbers in, numbers out.

mod special;

pub use special::{f_cdf, f_quantile, f_sf, ln_gamma, regularized_incomplete_beta};

/// One group: its size, the sum of its values and their sample variance (n − 1).
#[derive(Debug, Clone, PartialEq)]
pub struct GroupSummary {
    /// Name ("one-way").
    pub name: String,
    /// Number of values (≥ 2).
    pub count: u64,
    /// Sum of the values.
    pub sum: f64,
    /// Sample variance of the values (divisor n − 1).
    pub variance: f64,
}

impl GroupSummary {
    /// The summary of raw values.
    pub fn from_samples(name: &str, values: &[f64]) -> Result<GroupSummary, StatsError> {
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(StatsError(format!("group {name:?}: the value {v} is not a finite number")));
        }
        if values.len() < 2 {
            return Err(StatsError(format!(
                "group {name:?} has {} value(s); a variance needs at least 2",
                values.len()
            )));
        }
        let n = values.len() as f64;
        let sum: f64 = values.iter().sum();
        let mean = sum / n;
        let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        Ok(GroupSummary { name: name.to_owned(), count: values.len() as u64, sum, variance })
    }

    /// The group's mean.
    pub fn average(&self) -> f64 {
        self.sum / self.count as f64
    }
}

/// The ANOVA table.
#[derive(Debug, Clone, PartialEq)]
pub struct Anova {
    /// The groups, as given.
    pub groups: Vec<GroupSummary>,
    /// Between-group sum of squares.
    pub ss_between: f64,
    /// Within-group sum of squares.
    pub ss_within: f64,
    /// Degrees of freedom between groups (k − 1).
    pub df_between: u64,
    /// Degrees of freedom within groups (N − k).
    pub df_within: u64,
    /// Mean squares.
    pub ms_between: f64,
    /// Mean squares within.
    pub ms_within: f64,
    /// The F statistic.
    pub f: f64,
    /// P(F' ≥ F) under the null hypothesis.
    pub p_value: f64,
    /// The significance level of `f_critical`.
    pub alpha: f64,
    /// The F value exceeded with probability `alpha`.
    pub f_critical: f64,
}

/// Input the analysis cannot use, with what is wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatsError(pub String);

impl std::fmt::Display for StatsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for StatsError {}

/// Single-factor ANOVA of `groups` at significance `alpha`.
pub fn anova(groups: &[GroupSummary], alpha: f64) -> Result<Anova, StatsError> {
    if groups.len() < 2 {
        return Err(StatsError(format!("an analysis of variance needs at least 2 groups, got {}", groups.len())));
    }
    if !(alpha.is_finite() && alpha > 0.0 && alpha < 1.0) {
        return Err(StatsError(format!("the significance level must be in (0, 1), got {alpha}")));
    }
    for g in groups {
        if g.count < 2 {
            return Err(StatsError(format!("group {:?} has {} run(s); each group needs at least 2", g.name, g.count)));
        }
        if !g.sum.is_finite() {
            return Err(StatsError(format!("group {:?}: the sum {} is not a finite number", g.name, g.sum)));
        }
        if !(g.variance.is_finite() && g.variance >= 0.0) {
            return Err(StatsError(format!(
                "group {:?}: the variance {} is not a non-negative number",
                g.name, g.variance
            )));
        }
        if g.variance == 0.0 {
            return Err(StatsError(format!(
                "group {:?} has zero variance (all its values are equal); the F test assumes spread within every group",
                g.name
            )));
        }
    }
    let n: u64 = groups.iter().map(|g| g.count).sum();
    let total: f64 = groups.iter().map(|g| g.sum).sum();
    let grand = total / n as f64;
    let ss_between: f64 = groups.iter().map(|g| g.count as f64 * (g.average() - grand).powi(2)).sum();
    let ss_within: f64 = groups.iter().map(|g| (g.count - 1) as f64 * g.variance).sum();
    let df_between = groups.len() as u64 - 1;
    let df_within = n - groups.len() as u64;
    let ms_between = ss_between / df_between as f64;
    let ms_within = ss_within / df_within as f64;
    let f = ms_between / ms_within;
    let (d1, d2) = (df_between as f64, df_within as f64);
    let p_value = f_sf(f, d1, d2).clamp(0.0, 1.0);
    let f_critical = f_quantile(1.0 - alpha, d1, d2);
    Ok(Anova {
        groups: groups.to_vec(),
        ss_between,
        ss_within,
        df_between,
        df_within,
        ms_between,
        ms_within,
        f,
        p_value,
        alpha,
        f_critical,
    })
}
