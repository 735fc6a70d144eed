//! `hrc status`: the nodes on the bus with their health, as `ros2 node list` and
//! `ros2 topic hz` do: what each node is, where it runs, its state and why, what it
//! reads and writes per channel and how fast, and its counters (messages dropped and
//! why).

use std::time::{Duration, Instant};

use anyhow::bail;
use hrc_msgs::{channels, hrc};
use hrc_node::{Directory, NodeKind, NodeState, STATUS_TIMEOUT_S};
use serde_json::json;

use crate::bus::Global;

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// How long to listen, s (nodes report at 2 Hz).
    #[arg(long, default_value_t = 1.5)]
    seconds: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

pub fn run(global: &Global, args: &StatusArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        bail!("--seconds must be in (0, 600], got {}", args.seconds);
    }
    let url = global.url(None);
    let lcm = hrc_bus::Lcm::new(Some(&url))?;
    let statuses = lcm.subscribe::<hrc::NodeStatus>(channels::NODE_STATUS, 4096)?;
    let mut dir = Directory::new();
    let until = Instant::now() + Duration::from_secs_f64(args.seconds);
    while Instant::now() < until {
        if let Ok(Some(Ok(s))) = statuses.recv_timeout(Duration::from_millis(50)) {
            dir.on_status(&s.msg, hrc_bus::now_utime());
        }
    }
    let now = hrc_bus::now_utime();
    let mut entries: Vec<_> = dir.entries().to_vec();
    let order = |k: Option<NodeKind>| k.map_or(usize::MAX, |k| NodeKind::ALL.iter().position(|x| *x == k).unwrap_or(0));
    entries.sort_by_key(|e| (order(e.kind), e.status.started_utime));
    if args.json {
        let nodes: Vec<serde_json::Value> = entries
            .iter()
            .map(|e| {
                let s = &e.status;
                json!({
                    "node": s.node,
                    "instance_id": format!("{:x}", s.instance_id),
                    "host": s.host,
                    "pid": s.pid,
                    "state": NodeState::from_code(s.state).map_or("unknown", |st| st.name()),
                    "detail": s.detail,
                    "age_s": e.age_s(now),
                    "up_s": (s.utime - s.started_utime) as f64 * 1e-6,
                    "streams": s.streams.iter().map(|st| json!({
                        "channel": st.channel, "direction": if st.output { "out" } else { "in" },
                        "rate_hz": st.rate_hz, "count": st.count,
                        "refused": st.refused, "second_source": st.second_source,
                    })).collect::<Vec<_>>(),
                    "counters": s.counters.iter().map(|c| (c.name.clone(), json!(c.value))).collect::<serde_json::Map<_, _>>(),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&json!({ "bus": url, "nodes": nodes }))?);
        return Ok(());
    }
    if entries.is_empty() {
        println!("no node reported on {url} within {:.1} s", args.seconds);
        std::process::exit(3);
    }
    println!("{} node(s) on {url}", entries.len());
    for e in &entries {
        let s = &e.status;
        let state = NodeState::from_code(s.state).map_or("unknown", |st| st.name());
        let state = if e.age_s(now) > STATUS_TIMEOUT_S {
            format!("gone (last heard {:.1} s ago, {state})", e.age_s(now))
        } else {
            state.to_owned()
        };
        println!(
            "{:<14} {:<10} {}:{} up {:.1} s, instance {:x}{}",
            s.node,
            state,
            s.host,
            s.pid,
            (s.utime - s.started_utime) as f64 * 1e-6,
            s.instance_id,
            if s.detail.is_empty() { String::new() } else { format!(" — {}", s.detail) }
        );
        for st in &s.streams {
            let mut dropped = String::new();
            if st.refused > 0 {
                dropped.push_str(&format!("  refused {}", st.refused));
            }
            if st.second_source > 0 {
                dropped.push_str(&format!("  from a second source {}", st.second_source));
            }
            println!(
                "    {:<4} {:<28} {:>8.1} Hz  {:>10}{dropped}",
                if st.output { "out" } else { "in" },
                st.channel,
                st.rate_hz,
                st.count
            );
        }
        if !s.counters.is_empty() {
            let c: Vec<String> = s.counters.iter().map(|c| format!("{} {}", c.name, c.value)).collect();
            println!("    counters: {}", c.join(", "));
        }
    }
    Ok(())
}
