//! `hrc bus-check`: latency and loss of the project's two fast streams on this bus.

use std::time::{Duration, Instant};

use anyhow::bail;
use hrc_bus::{AnyOnChannel, Lcm, now_utime};
use hrc_msgs::{AnyMessage, channels, hrc};

#[derive(Debug, clap::Args)]
pub struct BusCheckArgs {
    /// How long to stream, s.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// UR10e state rate, Hz.
    #[arg(long, default_value_t = 500.0)]
    state_hz: f64,
    /// Mocap frame rate, Hz.
    #[arg(long, default_value_t = 120.0)]
    mocap_hz: f64,
}

/// Results of one run.
#[derive(Debug)]
pub struct Report {
    sent: [u64; 2],
    received: [u64; 2],
    lost_by_seq: [u64; 2],
    latency_us: Vec<i64>,
}

fn percentile(sorted: &[i64], p: f64) -> i64 {
    if sorted.is_empty() {
        return 0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut l = self.latency_us.clone();
        l.sort_unstable();
        writeln!(f, "stream           sent   received   lost (by seq)")?;
        for (i, name) in ["ur10e state", "mocap"].iter().enumerate() {
            writeln!(f, "{name:<12} {:>8} {:>10} {:>15}", self.sent[i], self.received[i], self.lost_by_seq[i])?;
        }
        writeln!(
            f,
            "state publish->receive latency: median {} us, p90 {} us, p99 {} us, max {} us ({} samples)",
            percentile(&l, 0.5),
            percentile(&l, 0.9),
            percentile(&l, 0.99),
            l.last().copied().unwrap_or(0),
            l.len()
        )
    }
}

pub fn run(lcm_url: Option<&str>, args: &BusCheckArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds must be positive, got {}", args.seconds);
    }
    for (name, hz) in [("--state-hz", args.state_hz), ("--mocap-hz", args.mocap_hz)] {
        if !(hz.is_finite() && hz > 0.0 && hz <= 10_000.0) {
            bail!("{name} must be in (0, 10000], got {hz}");
        }
    }
    if lcm_url.is_some_and(|u| u.starts_with("memq") || u.starts_with("file")) {
        bail!("bus-check needs a network provider (udpm); memq and file do not reach a second instance");
    }
    let report = measure(lcm_url, args)?;
    print!("{report}");
    Ok(())
}

fn measure(lcm_url: Option<&str>, args: &BusCheckArgs) -> anyhow::Result<Report> {
    let rx = Lcm::new(lcm_url)?;
    let tx = Lcm::new(lcm_url)?;
    let pattern = format!("{}|{}", channels::UR10E_STATE, channels::MOCAP);
    let sub = rx.subscribe_as::<AnyOnChannel>(&pattern, 1 << 16)?;
    let _dispatch = rx.spawn_dispatcher();

    let duration = Duration::from_secs_f64(args.seconds);
    let state_period = Duration::from_secs_f64(1.0 / args.state_hz);
    let mocap_period = Duration::from_secs_f64(1.0 / args.mocap_hz);
    let mut report = Report { sent: [0; 2], received: [0; 2], lost_by_seq: [0; 2], latency_us: Vec::new() };
    let mut next_seq = [0i64; 2];
    let mut state = hrc::Ur10eState { robot_mode: 7, safety_mode: 1, ..Default::default() };
    let mut mocap = hrc::MocapFrame {
        num_bodies: 2,
        bodies: vec![
            hrc::RigidBody { id: 1, name: "turtlebot".into(), tracking_valid: true, ..Default::default() },
            hrc::RigidBody { id: 2, name: "operator_hand".into(), tracking_valid: true, ..Default::default() },
        ],
        ..Default::default()
    };
    let start = Instant::now();
    let (mut next_state, mut next_mocap, mut next_progress) = (start, start, start + Duration::from_secs(1));
    let mut drain = |report: &mut Report| {
        while let Some(r) = sub.try_recv() {
            let Ok(m) = r else { continue };
            let (i, seq) = match &m.msg.0 {
                AnyMessage::Ur10eState(s) => {
                    report.latency_us.push(m.recv_utime - s.utime);
                    (0, s.seq)
                }
                AnyMessage::Mocap(f) => (1, f.seq),
                _ => continue,
            };
            report.received[i] += 1;
            if seq > next_seq[i] {
                report.lost_by_seq[i] += (seq - next_seq[i]) as u64;
            }
            next_seq[i] = next_seq[i].max(seq + 1);
        }
    };
    while start.elapsed() < duration {
        let now = Instant::now();
        if now >= next_state {
            state.seq = report.sent[0] as i64;
            state.utime = now_utime();
            tx.publish(channels::UR10E_STATE, &state)?;
            report.sent[0] += 1;
            next_state += state_period;
        }
        if now >= next_mocap {
            mocap.seq = report.sent[1] as i64;
            mocap.frame_number = mocap.seq;
            mocap.utime = now_utime();
            tx.publish(channels::MOCAP, &mocap)?;
            report.sent[1] += 1;
            next_mocap += mocap_period;
        }
        if now >= next_progress {
            drain(&mut report);
            eprintln!(
                "  {:>4.0} s: sent {} / {}, received {} / {}",
                start.elapsed().as_secs_f64(),
                report.sent[0],
                report.sent[1],
                report.received[0],
                report.received[1]
            );
            next_progress += Duration::from_secs(1);
        }
        let wake = next_state.min(next_mocap);
        let now = Instant::now();
        if wake > now {
            std::thread::sleep(wake - now);
        }
    }
    // Let the last messages arrive.
    std::thread::sleep(Duration::from_millis(200));
    drain(&mut report);
    // Messages missing at the end of a stream are losses too.
    for ((lost, sent), next) in report.lost_by_seq.iter_mut().zip(report.sent).zip(next_seq) {
        *lost += (sent as i64 - next).max(0) as u64;
    }
    Ok(report)
}
