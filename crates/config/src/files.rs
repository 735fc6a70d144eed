//! The four kinds of TOML file the project reads, told apart by their top-level keys, so
//! that a file given to the wrong command is named for what it is ("a job scenario,
//! which `hrc up --scenario` takes") instead of failing on its first unknown field.

/// A kind of file the project reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// The cell configuration (`config/cell.toml`: `[cbf]`, `[watchdog]`, …).
    CellConfig,
    /// A cell file (`config/cell-ur10e.toml`: `[nodes]`, `[robot]`, …).
    CellFile,
    /// A job scenario (`scenarios/paper_job.toml`: `[[tasks]]`).
    JobScenario,
    /// A prediction scenario (`scenarios/paper_turtlebot_blocks_place.toml`: `[task]`).
    PredictionScenario,
    /// A calibration of the twin's robot model (`hrc calibrate --out`: `[calibration]`).
    RobotCalibration,
}

impl FileKind {
    /// The kind of `text` by its top-level keys; `None` if it is not TOML or none fits.
    pub fn of(text: &str) -> Option<FileKind> {
        let table: toml::Table = text.parse().ok()?;
        let has = |k: &str| table.contains_key(k);
        if has("tasks") {
            Some(FileKind::JobScenario)
        } else if has("task") {
            Some(FileKind::PredictionScenario)
        } else if has("calibration") {
            Some(FileKind::RobotCalibration)
        } else if has("nodes") || has("robot") {
            Some(FileKind::CellFile)
        } else if has("cbf") || has("watchdog") {
            Some(FileKind::CellConfig)
        } else {
            None
        }
    }

    /// What the file is, with an article ("a job scenario").
    pub fn name(self) -> &'static str {
        match self {
            FileKind::CellConfig => "a cell configuration",
            FileKind::CellFile => "a cell file",
            FileKind::JobScenario => "a job scenario",
            FileKind::PredictionScenario => "a prediction scenario",
            FileKind::RobotCalibration => "a calibration of the twin",
        }
    }

    /// The options that take this kind of file.
    pub fn taken_by(self) -> &'static str {
        match self {
            FileKind::CellConfig => "--config of hrc up, predict, controller, twin, voice and operator",
            FileKind::CellFile => "hrc up --cell",
            FileKind::JobScenario => "--scenario of hrc up, experiment, sim, voice and operator",
            FileKind::PredictionScenario => "hrc predict --scenario",
            FileKind::RobotCalibration => {
                "--calibration of hrc predict, twin, validate and fidelity, hrc up --twin-calibration, a cell file's [cell] calibration"
            }
        }
    }

    /// If `text` is another kind than `expected`, the sentence that says so.
    pub fn mismatch(text: &str, expected: FileKind) -> Option<String> {
        let found = FileKind::of(text)?;
        (found != expected).then(|| {
            format!(
                "this is {} (for {}), not {} (for {})",
                found.name(),
                found.taken_by(),
                expected.name(),
                expected.taken_by()
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_file_is_told_apart() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        for (file, kind) in [
            ("config/cell.toml", FileKind::CellConfig),
            ("config/cell-ur10e.toml", FileKind::CellFile),
            ("scenarios/paper_job.toml", FileKind::JobScenario),
            ("scenarios/paper_turtlebot_blocks_place.toml", FileKind::PredictionScenario),
            ("scenarios/free_path.toml", FileKind::PredictionScenario),
            ("scenarios/moving_obstacle.toml", FileKind::PredictionScenario),
            ("scenarios/link_only_collision.toml", FileKind::PredictionScenario),
        ] {
            let text = std::fs::read_to_string(format!("{root}/{file}")).expect(file);
            assert_eq!(FileKind::of(&text), Some(kind), "{file}");
            assert_eq!(FileKind::mismatch(&text, kind), None, "{file}");
        }
        assert_eq!(FileKind::of("not = [toml"), None);
        assert_eq!(FileKind::of("name = \"x\""), None);
        let job = "mode = \"one-way\"\n[[tasks]]\nname = \"a\"\n";
        let m = FileKind::mismatch(job, FileKind::PredictionScenario).expect("a mismatch");
        assert!(m.starts_with("this is a job scenario (for --scenario of hrc up"), "{m}");
        assert!(m.ends_with("not a prediction scenario (for hrc predict --scenario)"), "{m}");
    }
}
