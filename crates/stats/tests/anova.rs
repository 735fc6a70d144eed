//! The paper's Table I from its summary values, known distribution values, bad input,
//! and an independent implementation (scipy) on random samples.

use hrc_stats::{GroupSummary, StatsError, anova, f_cdf, f_quantile, ln_gamma, regularized_incomplete_beta};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn g(name: &str, count: u64, sum: f64, variance: f64) -> GroupSummary {
    GroupSummary { name: name.into(), count, sum, variance }
}

fn round(x: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (x * s).round() / s
}

#[test]
fn reproduces_the_papers_table_one() {
    let t = anova(&[g("one-way", 12, 1379.0, 34.629), g("bidirectional", 12, 1149.0, 257.841)], 0.05).expect("valid");
    assert_eq!(round(t.f, 3), 15.073);
    assert_eq!(round(t.p_value, 5), 0.00080);
    assert_eq!(round(t.f_critical, 5), 4.30095);
    assert_eq!((t.df_between, t.df_within), (1, 22));
    assert_eq!(round(t.groups[0].average(), 3), 114.917);
    assert_eq!(round(t.groups[1].average(), 2), 95.75);
}

#[test]
fn known_values_of_the_special_functions() {
    // Γ(5) = 24, Γ(1/2) = √π.
    assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
    assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-13);
    // I_x(1, 1) = x; I_x(a, b) + I_{1-x}(b, a) = 1.
    assert!((regularized_incomplete_beta(0.3, 1.0, 1.0) - 0.3).abs() < 1e-14);
    let s = regularized_incomplete_beta(0.37, 2.5, 7.0) + regularized_incomplete_beta(0.63, 7.0, 2.5);
    assert!((s - 1.0).abs() < 1e-13);
    // F(1, d): F = t², so P(F ≤ t²) = P(|T| ≤ t); for d = 1 (Cauchy): P(|T| ≤ 1) = 1/2.
    assert!((f_cdf(1.0, 1.0, 1.0) - 0.5).abs() < 1e-13);
    // F(2, 2): CDF = f / (1 + f).
    assert!((f_cdf(3.0, 2.0, 2.0) - 0.75).abs() < 1e-13);
    assert!((f_quantile(0.75, 2.0, 2.0) - 3.0).abs() < 1e-10);
}

#[test]
fn bad_input_is_named() {
    let ok = g("a", 12, 100.0, 2.0);
    let err = |groups: &[GroupSummary]| anova(groups, 0.05).expect_err("refused").to_string();
    assert!(err(std::slice::from_ref(&ok)).contains("at least 2 groups"));
    assert!(err(&[ok.clone(), g("b", 1, 10.0, 1.0)]).contains("\"b\" has 1 run"));
    assert!(err(&[ok.clone(), g("flat", 12, 120.0, 0.0)]).contains("\"flat\" has zero variance"));
    assert!(err(&[ok.clone(), g("neg", 12, 120.0, -1.0)]).contains("not a non-negative number"));
    assert!(err(&[ok.clone(), g("nan", 12, f64::NAN, 1.0)]).contains("not a finite number"));
    assert!(anova(&[ok.clone(), ok.clone()], 1.5).expect_err("alpha").to_string().contains("significance level"));
    assert!(GroupSummary::from_samples("x", &[1.0]).expect_err("one").to_string().contains("at least 2"));
    assert!(GroupSummary::from_samples("x", &[1.0, f64::INFINITY]).is_err());
}

#[test]
fn bad_input_carries_its_data() {
    let ok = g("a", 12, 100.0, 2.0);
    assert_eq!(anova(std::slice::from_ref(&ok), 0.05), Err(StatsError::TooFewGroups { groups: 1 }));
    assert_eq!(anova(&[ok.clone(), ok.clone()], 1.5), Err(StatsError::Alpha { alpha: 1.5 }));
    assert_eq!(
        anova(&[ok.clone(), g("b", 1, 10.0, 1.0)], 0.05),
        Err(StatsError::TooFewRuns { group: "b".into(), count: 1 })
    );
    assert_eq!(
        anova(&[ok.clone(), g("neg", 12, 120.0, -1.0)], 0.05),
        Err(StatsError::BadVariance { group: "neg".into(), variance: -1.0 })
    );
    assert_eq!(
        anova(&[ok.clone(), g("flat", 12, 120.0, 0.0)], 0.05),
        Err(StatsError::ZeroVariance { group: "flat".into() })
    );
    assert!(matches!(
        anova(&[ok.clone(), g("inf", 12, f64::INFINITY, 1.0)], 0.05),
        Err(StatsError::NonFiniteSum { group, .. }) if group == "inf"
    ));
    assert_eq!(GroupSummary::from_samples("x", &[1.0]), Err(StatsError::TooFewValues { group: "x".into(), count: 1 }));
    assert_eq!(
        GroupSummary::from_samples("x", &[1.0, f64::INFINITY]),
        Err(StatsError::NonFiniteValue { group: "x".into(), value: f64::INFINITY })
    );
}

/// scipy.stats.f_oneway and scipy.stats.f.ppf on the same samples (CI installs scipy).
#[test]
fn agrees_with_scipy_on_random_samples() {
    let python = std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".into());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x2545_f491_4f6c_dd1d);
    let mut next = move || rng.random::<f64>();
    let mut cases = Vec::new();
    for k in 0..40 {
        let groups = 2 + k % 4;
        let data: Vec<Vec<f64>> = (0..groups)
            .map(|j| {
                let n = 2 + ((k * 7 + j * 3) % 14);
                (0..n).map(|_| 90.0 + 10.0 * j as f64 * (k % 3) as f64 + 30.0 * next()).collect()
            })
            .collect();
        cases.push(data);
    }
    // Widely separated groups, p-values far below 1e-10 (the experiment's own case):
    // compared relatively.
    for k in 0..10 {
        let data: Vec<Vec<f64>> = (0..2 + k % 2)
            .map(|j| (0..6 + k).map(|_| 50.0 + (8.0 + 4.0 * k as f64) * j as f64 + 3.0 * next()).collect())
            .collect();
        cases.push(data);
    }
    let json: Vec<String> = cases
        .iter()
        .map(|c| {
            format!(
                "[{}]",
                c.iter()
                    .map(|g| format!("[{}]", g.iter().map(|v| format!("{v:.17e}")).collect::<Vec<_>>().join(",")))
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    let script = format!(
        "import json, scipy.stats as s\ncases = json.loads('[{}]')\nfor c in cases:\n    r = s.f_oneway(*c)\n    \
         k = len(c); n = sum(len(g) for g in c)\n    print(repr(float(r.statistic)), repr(float(r.pvalue)), repr(float(s.f.ppf(0.95, k - 1, n - k))))\n",
        json.join(",")
    );
    let out = std::process::Command::new(&python)
        .arg("-c")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("{python} runs: {e}"));
    assert!(
        out.status.success(),
        "scipy is needed (the CI script installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout).lines().map(str::to_owned).collect();
    assert_eq!(lines.len(), cases.len());
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let (mut worst_small_p, mut smallest_p) = (0.0f64, 1.0f64);
    for (c, line) in cases.iter().zip(&lines) {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().expect("number")).collect();
        let groups: Vec<GroupSummary> = c
            .iter()
            .enumerate()
            .map(|(i, s)| GroupSummary::from_samples(&format!("g{i}"), s).expect("summary"))
            .collect();
        let t = anova(&groups, 0.05).expect("valid");
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
        worst.0 = worst.0.max(rel(t.f, v[0]));
        worst.1 = worst.1.max((t.p_value - v[1]).abs().min(rel(t.p_value, v[1])));
        worst.2 = worst.2.max(rel(t.f_critical, v[2]));
        if v[1] < 1e-10 {
            worst_small_p = worst_small_p.max(rel(t.p_value, v[1]));
            smallest_p = smallest_p.min(v[1]);
        }
    }
    eprintln!("p below 1e-10 (down to {smallest_p:.1e}): rel {worst_small_p:.1e}");
    assert!(smallest_p < 1e-20, "the separated cases reach tiny p-values");
    assert!(worst_small_p < 1e-8, "small p-values differ relatively by {worst_small_p}");
    eprintln!(
        "vs scipy over {} cases: F rel {:.1e}, p {:.1e}, F crit rel {:.1e}",
        cases.len(),
        worst.0,
        worst.1,
        worst.2
    );
    assert!(worst.0 < 1e-10, "F differs by {}", worst.0);
    assert!(worst.1 < 1e-10, "p differs by {}", worst.1);
    assert!(worst.2 < 1e-9, "F crit differs by {}", worst.2);
}
