//! The scenario files of `scenarios/`, built into the binary so that an installed `hrc`
//! runs them without a source tree. A `--scenario` value that names an existing file is
//! that file; otherwise it may name a shipped scenario (`paper_job`, `paper_job.toml` or
//! `scenarios/paper_job.toml`). The scene and the cell configuration are built in by
//! their own crates (`hrc_twin::Scene::Shipped`, `hrc_config::DEFAULT_CELL_TOML`).

use std::path::Path;

use anyhow::Context;

/// The shipped scenarios: (name, contents).
pub const SCENARIOS: [(&str, &str); 5] = [
    ("paper_job", include_str!("../scenarios/paper_job.toml")),
    ("paper_turtlebot_blocks_place", include_str!("../scenarios/paper_turtlebot_blocks_place.toml")),
    ("free_path", include_str!("../scenarios/free_path.toml")),
    ("moving_obstacle", include_str!("../scenarios/moving_obstacle.toml")),
    ("link_only_collision", include_str!("../scenarios/link_only_collision.toml")),
];

/// The shipped scenario `name` (with or without `scenarios/` and `.toml`).
pub fn scenario(name: &str) -> Option<&'static str> {
    let stem = name.strip_prefix("scenarios/").unwrap_or(name);
    let stem = stem.strip_suffix(".toml").unwrap_or(stem);
    SCENARIOS.iter().find(|(n, _)| *n == stem).map(|(_, text)| *text)
}

/// The text of a `--scenario` value and where it came from: the file when it exists,
/// else the shipped scenario of that name.
pub fn read_scenario(value: &Path) -> anyhow::Result<(String, String)> {
    if !value.exists()
        && let Some(text) = value.to_str().and_then(scenario)
    {
        return Ok((text.to_owned(), format!("{} (built in)", shipped_path(value))));
    }
    let text = std::fs::read_to_string(value).with_context(|| {
        format!(
            "reading {} (a scenario file, or the name of a shipped scenario: {})",
            value.display(),
            SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        )
    })?;
    Ok((text, value.display().to_string()))
}

fn shipped_path(value: &Path) -> String {
    let name = value.to_string_lossy();
    let stem = name.strip_prefix("scenarios/").unwrap_or(&name);
    format!("scenarios/{}.toml", stem.strip_suffix(".toml").unwrap_or(stem))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scenario_file_is_shipped_and_only_those() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
            .expect("scenarios/")
            .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".toml").map(str::to_owned))
            .collect();
        on_disk.sort();
        let mut shipped: Vec<String> = SCENARIOS.iter().map(|(n, _)| (*n).to_owned()).collect();
        shipped.sort();
        assert_eq!(on_disk, shipped);
        for (name, text) in SCENARIOS {
            let file = std::fs::read_to_string(dir.join(format!("{name}.toml"))).expect("file");
            assert_eq!(file, text, "{name}");
        }
    }

    #[test]
    fn a_value_names_a_file_first_then_a_shipped_scenario() {
        for v in ["free_path", "free_path.toml", "scenarios/free_path.toml"] {
            assert_eq!(scenario(v), Some(SCENARIOS[2].1), "{v}");
        }
        let (_, origin) = read_scenario(Path::new("free_path")).expect("shipped");
        assert_eq!(origin, "scenarios/free_path.toml (built in)");
        let tmp = std::env::temp_dir().join(format!("hrc-shipped-{}.toml", std::process::id()));
        std::fs::write(&tmp, "x = 1\n").expect("write");
        let (text, origin) = read_scenario(&tmp).expect("file");
        assert_eq!((text.as_str(), origin), ("x = 1\n", tmp.display().to_string()));
        let _ = std::fs::remove_file(&tmp);
        let e = read_scenario(Path::new("no_such_job")).expect_err("unknown").to_string();
        assert!(e.starts_with("reading no_such_job (a scenario file, or the name of a shipped scenario: paper_job,"));
    }
}
