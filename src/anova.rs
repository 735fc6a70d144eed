//! `hrc anova`: single-factor ANOVA from raw samples (a CSV file) or from group
//! summaries (`--group NAME,COUNT,SUM,VARIANCE`), printed in the shape of the paper's
//! Table I, or as JSON.

use std::path::PathBuf;

use anyhow::{Context, bail};
use hrc_stats::{Anova, GroupSummary, anova};

#[derive(Debug, clap::Args)]
pub struct AnovaArgs {
    /// CSV file of raw samples with a header row (one row per run).
    #[arg(value_name = "FILE.csv", conflicts_with = "groups")]
    csv: Option<PathBuf>,
    /// A group summary NAME,COUNT,SUM,VARIANCE (sample variance); repeat for each group.
    #[arg(long = "group", value_name = "NAME,COUNT,SUM,VARIANCE", value_parser = parse_group)]
    groups: Vec<GroupSummary>,
    /// The CSV column that names the group.
    #[arg(long, default_value = "group")]
    group_column: String,
    /// The CSV column that holds the value.
    #[arg(long, default_value = "value")]
    value_column: String,
    /// Significance level of F crit.
    #[arg(long, default_value_t = 0.05)]
    alpha: f64,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

fn parse_group(s: &str) -> Result<GroupSummary, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [name, count, sum, variance] = parts[..] else {
        return Err(format!("expected NAME,COUNT,SUM,VARIANCE, got {s:?}"));
    };
    let count: u64 = count.parse().map_err(|_| format!("COUNT {count:?} is not a whole number"))?;
    let sum: f64 = sum.parse().map_err(|_| format!("SUM {sum:?} is not a number"))?;
    let variance: f64 = variance.parse().map_err(|_| format!("VARIANCE {variance:?} is not a number"))?;
    if name.is_empty() {
        return Err("the group needs a name".into());
    }
    Ok(GroupSummary { name: name.to_owned(), count, sum, variance })
}

/// Groups from a CSV text (RFC 4180, read by the `csv` crate: quoted fields may hold
/// commas, quotes and line breaks; a UTF-8 byte-order mark is skipped; blank lines are
/// skipped): the values of `value_column` by `group_column`, in order of first
/// appearance. A row with another number of fields than the header, an empty group
/// name or a value that is not a number is an error naming its line and column.
pub fn groups_from_csv(
    text: &str,
    origin: &str,
    group_column: &str,
    value_column: &str,
) -> anyhow::Result<Vec<GroupSummary>> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_reader(text.as_bytes());
    let line_of = |e: &csv::Error| e.position().map_or(String::new(), |p| format!(":{}", p.line()));
    let header: Vec<String> = match reader.headers() {
        Ok(h) if h.iter().any(|f| !f.is_empty()) => h.iter().map(str::to_owned).collect(),
        Ok(_) => bail!("{origin}: the file is empty"),
        Err(e) => bail!("{origin}{}: not a CSV file: {e}", line_of(&e)),
    };
    let col = |name: &str| header.iter().position(|h| h == name);
    let missing: Vec<&str> = [group_column, value_column].into_iter().filter(|c| col(c).is_none()).collect();
    if !missing.is_empty() {
        bail!(
            "{origin}: missing column(s) {} (the header has: {}); choose them with --group-column and --value-column",
            missing.iter().map(|m| format!("{m:?}")).collect::<Vec<_>>().join(", "),
            header.join(", ")
        );
    }
    let (gi, vi) = (col(group_column).unwrap_or(0), col(value_column).unwrap_or(0));
    let mut groups: Vec<(String, Vec<f64>)> = Vec::new();
    for row in reader.records() {
        let row = match row {
            Ok(r) => r,
            Err(e) => match e.kind() {
                csv::ErrorKind::UnequalLengths { pos, expected_len, len } => bail!(
                    "{origin}:{}: the row has {len} field(s), the header {expected_len}",
                    pos.as_ref().map_or(0, csv::Position::line)
                ),
                _ => bail!("{origin}{}: not a CSV file: {e}", line_of(&e)),
            },
        };
        let line = row.position().map_or(0, csv::Position::line);
        let (g, v) = (&row[gi], &row[vi]);
        if g.is_empty() {
            bail!("{origin}:{line}: column {group_column} (column {}) is empty: every row needs a group", gi + 1);
        }
        let v: f64 = v
            .parse()
            .with_context(|| format!("{origin}:{line}: {value_column} = {v:?} (column {}) is not a number", vi + 1))?;
        match groups.iter_mut().find(|(name, _)| name == g) {
            Some((_, vals)) => vals.push(v),
            None => groups.push((g.to_owned(), vec![v])),
        }
    }
    groups
        .iter()
        .map(|(name, vals)| GroupSummary::from_samples(name, vals).map_err(|e| anyhow::anyhow!("{origin}: {e}")))
        .collect()
}

/// The table in the shape of the paper's Table I.
pub fn table(t: &Anova) -> String {
    let mut s = String::new();
    s.push_str("SUMMARY\n");
    s.push_str(&format!("{:<16} {:>6} {:>12} {:>12} {:>12}\n", "Groups", "Count", "Sum", "Average", "Variance"));
    for g in &t.groups {
        s.push_str(&format!(
            "{:<16} {:>6} {:>12.3} {:>12.3} {:>12.3}\n",
            g.name,
            g.count,
            g.sum,
            g.average(),
            g.variance
        ));
    }
    s.push_str("\nANOVA\n");
    s.push_str(&format!(
        "{:<20} {:>12} {:>4} {:>12} {:>10} {:>10} {:>10}\n",
        "Source of Variation", "SS", "df", "MS", "F", "P-value", "F crit"
    ));
    // Five decimals as in the paper; below that, the digits that are there.
    let p = if t.p_value >= 1e-5 { format!("{:.5}", t.p_value) } else { format!("{:.2e}", t.p_value) };
    s.push_str(&format!(
        "{:<20} {:>12.3} {:>4} {:>12.3} {:>10.3} {:>10} {:>10.5}\n",
        "Between Groups", t.ss_between, t.df_between, t.ms_between, t.f, p, t.f_critical
    ));
    s.push_str(&format!("{:<20} {:>12.3} {:>4} {:>12.3}\n", "Within Groups", t.ss_within, t.df_within, t.ms_within));
    s.push_str(&format!("{:<20} {:>12.3} {:>4}\n", "Total", t.ss_between + t.ss_within, t.df_between + t.df_within));
    s.push_str(&format!(
        "\nF {} F crit at alpha = {}: the group means {}.\n",
        if t.f > t.f_critical { ">" } else { "<=" },
        t.alpha,
        if t.f > t.f_critical { "differ significantly" } else { "do not differ significantly" }
    ));
    s
}

/// The table as JSON.
pub fn json(t: &Anova) -> serde_json::Value {
    serde_json::json!({
        "groups": t.groups.iter().map(|g| serde_json::json!({
            "name": g.name, "count": g.count, "sum": g.sum, "average": g.average(), "variance": g.variance
        })).collect::<Vec<_>>(),
        "ss_between": t.ss_between, "ss_within": t.ss_within,
        "df_between": t.df_between, "df_within": t.df_within,
        "ms_between": t.ms_between, "ms_within": t.ms_within,
        "f": t.f, "p_value": t.p_value, "alpha": t.alpha, "f_critical": t.f_critical,
    })
}

pub fn run(args: &AnovaArgs) -> anyhow::Result<()> {
    let groups = match (&args.csv, args.groups.is_empty()) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            groups_from_csv(&text, &path.display().to_string(), &args.group_column, &args.value_column)?
        }
        (None, false) => args.groups.clone(),
        (None, true) => bail!("give a CSV file of samples or at least two --group NAME,COUNT,SUM,VARIANCE"),
    };
    let t = anova(&groups, args.alpha)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json(&t))?);
    } else {
        print!("{}", table(&t));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quoting_and_grouping() {
        let text = "seed,mode,job_time_s\n1,one-way,110\n2,\"bidirectional\",95\n3,one-way,118\n\n4,bidirectional,97\n";
        let g = groups_from_csv(text, "runs.csv", "mode", "job_time_s").expect("valid");
        assert_eq!(g.len(), 2);
        assert_eq!((g[0].name.as_str(), g[0].count, g[0].sum), ("one-way", 2, 228.0));
        assert_eq!((g[1].name.as_str(), g[1].count, g[1].sum), ("bidirectional", 2, 192.0));
        // A byte-order mark, and quoted fields with a comma, a quote and a line break.
        let text = "\u{feff}note,mode,t\n\"a, \"\"b\"\"\nc\",x,1\nplain,x,3\n\"\",y,2\n,y,4\n";
        let g = groups_from_csv(text, "bom.csv", "mode", "t").expect("valid");
        assert_eq!((g[0].name.as_str(), g[0].count, g[0].sum), ("x", 2, 4.0));
        assert_eq!((g[1].name.as_str(), g[1].count, g[1].sum), ("y", 2, 6.0));
        let e = groups_from_csv("a,b\n1,2\n", "x.csv", "mode", "b").expect_err("missing").to_string();
        assert!(e.contains("missing column(s) \"mode\""), "{e}");
        let e = groups_from_csv("mode,t\nx,abc\n", "x.csv", "mode", "t").expect_err("nan").to_string();
        assert!(e.contains("x.csv:2: t = \"abc\" (column 2) is not a number"), "{e}");
        // Ragged rows, short or long, and an empty group name are refused with their line.
        let e = groups_from_csv("mode,t\nx,1\nx\n", "x.csv", "mode", "t").expect_err("short").to_string();
        assert!(e.contains("x.csv:3: the row has 1 field(s), the header 2"), "{e}");
        let e = groups_from_csv("mode,t\nx,1,7\n", "x.csv", "mode", "t").expect_err("long").to_string();
        assert!(e.contains("x.csv:2: the row has 3 field(s), the header 2"), "{e}");
        let e = groups_from_csv("mode,t\nx,1\n,2\n", "x.csv", "mode", "t").expect_err("empty group").to_string();
        assert!(e.contains("x.csv:3: column mode (column 1) is empty"), "{e}");
        let e = groups_from_csv("mode,t\n\"x,1\n", "x.csv", "mode", "t").expect_err("open quote").to_string();
        assert!(e.starts_with("x.csv"), "{e}");
        assert!(groups_from_csv("", "x.csv", "mode", "t").is_err());
    }

    #[test]
    fn group_arguments() {
        let g = parse_group("one-way, 12, 1379, 34.629").expect("valid");
        assert_eq!((g.name.as_str(), g.count, g.sum, g.variance), ("one-way", 12, 1379.0, 34.629));
        assert!(parse_group("a,12,1").is_err());
        assert!(parse_group("a,1.5,1,1").expect_err("count").contains("whole number"));
        assert!(parse_group(",2,1,1").is_err());
    }
}
