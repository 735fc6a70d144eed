//! Single-factor analysis of variance, as in the paper's Table I: group
//! summaries (count, sum, average, variance), the between- and within-group sums of
//! squares, F, its p-value and the critical F at a significance level.
//!
//! The F distribution's CDF is the regularised incomplete beta function, computed here
//! (continued fraction, Lentz's method; log-gamma by Lanczos); the critical value is its
//! inverse by bisection. Pure: numbers in, numbers out.
//!
//! - `special`: those special functions, re-exported here: [`ln_gamma`],
//!   [`regularized_incomplete_beta`], and the F distribution's [`f_cdf`], [`f_sf`] and
//!   [`f_quantile`].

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
        if let Some(&value) = values.iter().find(|v| !v.is_finite()) {
            return Err(StatsError::NonFiniteValue { group: name.to_owned(), value });
        }
        if values.len() < 2 {
            return Err(StatsError::TooFewValues { group: name.to_owned(), count: values.len() });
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
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StatsError {
    /// A raw value of a group is NaN or infinite.
    #[error("group {group:?}: the value {value} is not a finite number")]
    NonFiniteValue {
        /// The group.
        group: String,
        /// The value.
        value: f64,
    },
    /// A group has fewer than 2 raw values, so no sample variance.
    #[error("group {group:?} has {count} value(s); a variance needs at least 2")]
    TooFewValues {
        /// The group.
        group: String,
        /// The values it has.
        count: usize,
    },
    /// Fewer than 2 groups to compare.
    #[error("an analysis of variance needs at least 2 groups, got {groups}")]
    TooFewGroups {
        /// The groups given.
        groups: usize,
    },
    /// The significance level is not in (0, 1).
    #[error("the significance level must be in (0, 1), got {alpha}")]
    Alpha {
        /// The level given.
        alpha: f64,
    },
    /// A group summary counts fewer than 2 runs.
    #[error("group {group:?} has {count} run(s); each group needs at least 2")]
    TooFewRuns {
        /// The group.
        group: String,
        /// Its count.
        count: u64,
    },
    /// A group summary's sum is NaN or infinite.
    #[error("group {group:?}: the sum {sum} is not a finite number")]
    NonFiniteSum {
        /// The group.
        group: String,
        /// Its sum.
        sum: f64,
    },
    /// A group summary's variance is negative, NaN or infinite.
    #[error("group {group:?}: the variance {variance} is not a non-negative number")]
    BadVariance {
        /// The group.
        group: String,
        /// Its variance.
        variance: f64,
    },
    /// A group's values are all equal: the F test assumes spread within every group.
    #[error(
        "group {group:?} has zero variance (all its values are equal); the F test assumes spread within every group"
    )]
    ZeroVariance {
        /// The group.
        group: String,
    },
}

/// Single-factor ANOVA of `groups` at significance `alpha`.
pub fn anova(groups: &[GroupSummary], alpha: f64) -> Result<Anova, StatsError> {
    if groups.len() < 2 {
        return Err(StatsError::TooFewGroups { groups: groups.len() });
    }
    if !(alpha.is_finite() && alpha > 0.0 && alpha < 1.0) {
        return Err(StatsError::Alpha { alpha });
    }
    for g in groups {
        let group = || g.name.clone();
        if g.count < 2 {
            return Err(StatsError::TooFewRuns { group: group(), count: g.count });
        }
        if !g.sum.is_finite() {
            return Err(StatsError::NonFiniteSum { group: group(), sum: g.sum });
        }
        if !(g.variance.is_finite() && g.variance >= 0.0) {
            return Err(StatsError::BadVariance { group: group(), variance: g.variance });
        }
        if g.variance == 0.0 {
            return Err(StatsError::ZeroVariance { group: group() });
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
