//! What every command shares: the bus (`--lcm-url`), the cell key (`--key`,
//! `HRC_KEY_FILE`), Ctrl-C, and running one node on its own.
//!
//! A process that holds the cell key is part of the cell: it signs what it publishes on
//! the authenticated channels and takes only what the key signed. Without a key the
//! cell is only as safe as the host: such a process runs only on a host-local bus
//! (`ttl=0`, or `memq://`), and says so when it starts.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, bail};
use hrc_bus::Lcm;
use hrc_bus::auth::CellKey;
use hrc_cell::harness::{Composition, Node};
use hrc_cell::nodes::NodeReport;
use hrc_node::Shutdown;

/// liblcm's own default provider.
pub const LIBLCM_DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";

/// The options every command takes.
#[derive(Debug, Clone, clap::Args)]
pub struct Global {
    /// LCM provider URL (udpm://GROUP:PORT?ttl=0, memq://, file:///PATH?mode=r|w).
    /// Default: liblcm's own, which honours LCM_DEFAULT_URL
    /// (udpm://239.255.76.67:7667?ttl=0).
    #[arg(long, global = true, value_name = "URL")]
    pub lcm_url: Option<String>,
    /// The cell key (made by `hrc key new FILE`): signs what this process publishes on
    /// the channels that can move the arm and refuses what it did not sign. Without
    /// one, only a host-local bus (ttl=0) is allowed.
    #[arg(long, global = true, value_name = "FILE", env = "HRC_KEY_FILE")]
    pub key: Option<PathBuf>,
    /// More detail on standard error (-v debug, -vv trace). RUST_LOG, when set, decides
    /// instead (e.g. RUST_LOG=hrc_bridge=debug).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Less on standard error (-q warnings and errors only, -qq errors only).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub quiet: u8,
}

/// An open bus and the key its nodes use.
#[derive(Debug, Clone)]
pub struct Bus {
    /// The bus.
    pub lcm: Lcm,
    /// The cell key, if any.
    pub key: Option<Arc<CellKey>>,
    /// The provider URL in use.
    pub url: String,
}

/// The `ttl` of a udpm URL (liblcm's default is 0).
fn ttl_of(url: &str) -> Option<u32> {
    if !url.starts_with("udpm://") {
        return None;
    }
    let query = url.split_once('?').map_or("", |(_, q)| q);
    Some(query.split('&').find_map(|kv| kv.strip_prefix("ttl=")).and_then(|v| v.parse().ok()).unwrap_or(0))
}

impl Global {
    /// The cell key of `--key` / `HRC_KEY_FILE`, if given.
    pub fn key(&self) -> anyhow::Result<Option<Arc<CellKey>>> {
        match &self.key {
            None => Ok(None),
            Some(p) => Ok(Some(Arc::new(CellKey::read(p).context("--key")?))),
        }
    }

    /// The URL this command uses: `--lcm-url`, else `default_url`, else liblcm's
    /// default (which honours `LCM_DEFAULT_URL`).
    pub fn url(&self, default_url: Option<&str>) -> String {
        self.lcm_url
            .clone()
            .or_else(|| default_url.map(str::to_owned))
            .or_else(|| std::env::var("LCM_DEFAULT_URL").ok().filter(|u| !u.is_empty()))
            .unwrap_or_else(|| LIBLCM_DEFAULT_URL.to_owned())
    }

    /// Opens the bus for a node of the cell (`default_url` when no `--lcm-url` is
    /// given). Without a key a bus that leaves the host is refused, and a host-local one
    /// is used with a warning.
    pub fn open(&self, default_url: Option<&str>) -> anyhow::Result<Bus> {
        let url = self.url(default_url);
        let key = self.key()?;
        if key.is_none() {
            if let Some(ttl) = ttl_of(&url)
                && ttl > 0
            {
                bail!(
                    "{url} reaches other hosts (ttl={ttl}), where anyone could speak for the cell: give the cell \
                     key with --key FILE or HRC_KEY_FILE (make one with `hrc key new FILE` and copy it to every \
                     host of the cell)"
                );
            }
            if !url.starts_with("memq") {
                eprintln!(
                    "warning: no cell key; any process on this host can publish commands on {url}. \
                     Give --key FILE (or HRC_KEY_FILE) for a cell that only its own processes can move."
                );
            }
        }
        let lcm = Lcm::new(Some(&url))?;
        Ok(Bus { lcm, key, url })
    }
}

/// Sets `shutdown` on Ctrl-C (SIGINT), so that a node ends cleanly and says so.
pub fn stop_on_ctrl_c(shutdown: &Shutdown) -> anyhow::Result<()> {
    let shutdown = shutdown.clone();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    std::thread::Builder::new().name("ctrl-c".into()).spawn(move || {
        rt.block_on(async {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = async {
                    while !shutdown.is_set() {
                        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    }
                } => {}
            }
        });
        shutdown.set();
    })?;
    Ok(())
}

/// Runs one node on its own until Ctrl-C or its end, with its status on the bus.
pub fn run_alone(bus: &Bus, node: impl Node + 'static) -> anyhow::Result<NodeReport> {
    let shutdown = Shutdown::new();
    stop_on_ctrl_c(&shutdown)?;
    let kind = node.kind();
    let mut c = Composition::new(bus.key.clone());
    c.add(node);
    let mut reports = c.run(&bus.lcm, &shutdown)?;
    reports.take(kind).with_context(|| format!("the {kind} node did not report"))
}
