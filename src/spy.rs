//! `hrc spy`: lcm-spy with the project's types.
//!
//! Runs LCM 1.5.3's own `lcm-gen --java` on the embedded schemas, compiles the classes
//! with the machine's `javac` against the wheel's `lcm.jar`, packs them with `jar`, and
//! starts `lcm.spy.Spy` with that jar on its class path.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail};
use hrc_native::LcmInstall;

#[derive(Debug, clap::Args)]
pub struct SpyArgs {
    /// Where to write the jar of project types (default: a temporary directory).
    #[arg(long, value_name = "FILE")]
    jar: Option<PathBuf>,
    /// Only build the jar and print its path; do not start lcm-spy.
    #[arg(long)]
    build_only: bool,
}

pub fn run(lcm_url: Option<&str>, args: &SpyArgs) -> anyhow::Result<()> {
    let lcm = LcmInstall::locate()?;
    let jar = match &args.jar {
        Some(j) => j.clone(),
        None => std::env::temp_dir().join(format!("hrc-spy-{}", std::process::id())).join("hrc_types.jar"),
    };
    build_jar(&lcm, &jar)?;
    if args.build_only {
        println!("{}", jar.display());
        return Ok(());
    }
    let mut cp = lcm.spy_classpath();
    cp.push(jar.clone());
    let cp = std::env::join_paths(cp).context("class path")?;
    let mut cmd = Command::new("java");
    cmd.args(["-server", "-Djava.net.preferIPv4Stack=true", "-Xmx128m", "-Xms64m", "-ea", "-cp"])
        .arg(cp)
        .arg("lcm.spy.Spy");
    if let Some(url) = lcm_url {
        cmd.arg(format!("--lcm-url={url}"));
    }
    eprintln!("starting lcm-spy with {} ({} project types)", jar.display(), crate::LCM_SCHEMAS.len());
    let status = cmd.status().context("cannot start `java` (install a JRE, e.g. Debian's default-jre)")?;
    if !status.success() {
        bail!("lcm-spy exited with {status}");
    }
    Ok(())
}

/// Generates, compiles and packs the Java classes of every project type into `jar`.
pub fn build_jar(lcm: &LcmInstall, jar: &Path) -> anyhow::Result<()> {
    let work = tempdir("hrc-spy-build")?;
    let schemas = work.join("lcm");
    std::fs::create_dir_all(&schemas)?;
    let mut files = Vec::new();
    for (name, text) in crate::LCM_SCHEMAS {
        let p = schemas.join(name);
        std::fs::write(&p, text)?;
        files.push(p);
    }
    let src = work.join("src");
    let classes = work.join("classes");
    std::fs::create_dir_all(&classes)?;
    run_tool(Command::new(lcm.lcm_gen()).arg("--java").arg("--jpath").arg(&src).args(&files), "lcm-gen --java")?;
    let mut java_files = Vec::new();
    collect(&src, "java", &mut java_files)?;
    if java_files.is_empty() {
        bail!("lcm-gen produced no Java sources in {}", src.display());
    }
    let lcm_jar = lcm.java_dir().join("lcm.jar");
    run_tool(
        Command::new("javac").arg("-nowarn").arg("-cp").arg(&lcm_jar).arg("-d").arg(&classes).args(&java_files),
        "javac (install a JDK, e.g. Debian's default-jdk-headless)",
    )?;
    if let Some(dir) = jar.parent() {
        std::fs::create_dir_all(dir)?;
    }
    run_tool(Command::new("jar").arg("cf").arg(jar).arg("-C").arg(&classes).arg("."), "jar")?;
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}

fn run_tool(cmd: &mut Command, what: &str) -> anyhow::Result<()> {
    let out = cmd.output().with_context(|| format!("cannot start {what}"))?;
    if !out.status.success() {
        bail!(
            "{what} failed ({}):\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

fn collect(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let p = e?.path();
        if p.is_dir() {
            collect(&p, ext, out)?;
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
    out.sort();
    Ok(())
}

fn tempdir(prefix: &str) -> std::io::Result<PathBuf> {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    let p = std::env::temp_dir().join(format!("{prefix}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&p)?;
    Ok(p)
}
