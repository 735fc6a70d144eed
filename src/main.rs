//! `hrc`: the command-line entry point. It parses arguments and calls into the crates;
//! every subcommand lives in its own module.

mod anova;
mod bridge;
mod buscheck;
mod experiment;
mod fidelity;
mod logs;
mod nodes;
mod predict;
mod reach;
mod spy;
mod talk;
mod up;

use clap::{Parser, Subcommand};

include!(concat!(env!("OUT_DIR"), "/lcm_schemas.rs"));

/// A UR10e that talks back: CBF-QP control, MuJoCo-twin prediction and voice dialog,
/// all over one LCM bus.
#[derive(Debug, Parser)]
#[command(name = "hrc", version, about, long_about = None)]
struct Cli {
    /// LCM provider URL (udpm://GROUP:PORT?ttl=0, memq://, file:///PATH?mode=r|w).
    /// Default: liblcm's own, which honours LCM_DEFAULT_URL
    /// (udpm://239.255.76.67:7667?ttl=0).
    #[arg(long, global = true, value_name = "URL")]
    lcm_url: Option<String>,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole cell in one process: simulated UR10e and mocap, controller, twin,
    /// decision layer, Alexa skill endpoint and speech, on the embedded paper job.
    /// `--scripted` adds a simulated operator that talks to the endpoint over HTTP.
    Up(up::UpArgs),
    /// Single-factor ANOVA (the paper's Table I) from a CSV of samples or from group
    /// summaries: F, p-value and F critical.
    Anova(anova::AnovaArgs),
    /// The paper's comparative experiment in the twin: the job per participant in both
    /// modes on simulated time, the one-way penalty, Table I, per-run CSV, Fig. 4 chart.
    Experiment(experiment::ExperimentArgs),
    /// Say one thing to the robot (the text channel) and print its reply.
    Say(talk::SayArgs),
    /// Talk to the robot interactively (the text channel, with history); prints what
    /// the robot says on its own too.
    Shell(talk::ShellArgs),
    /// Start lcm-spy with every project type decodable (builds the type jar first).
    Spy(spy::SpyArgs),
    /// Record, replay or inspect LCM logs.
    #[command(subcommand)]
    Log(logs::LogCommand),
    /// Measure the bus: publish a 500 Hz state stream and 120 Hz mocap, receive them on a
    /// second LCM instance, report latency (median, p99) and losses by sequence number.
    BusCheck(buscheck::BusCheckArgs),
    /// Predict a task in the MuJoCo twin from a scenario file: verdict, reason and
    /// verified relaxed alternatives.
    Predict(predict::PredictArgs),
    /// Measure the twin against the simulated robot: random scenes predicted by the twin
    /// and executed by the live controller on a mismatched plant; verdict agreement and
    /// errors of completion time and clearance.
    Fidelity(fidelity::FidelityArgs),
    /// Run the twin node: kept in sync from the bus, answers prediction requests.
    Twin(predict::TwinArgs),
    /// Move the simulated UR10e to a goal with the live controller, both on one bus (the
    /// control layer end to end on the embedded default cell); exits 2 if not reached.
    Reach(reach::ReachArgs),
    /// Run the live controller: one CBF-QP per UR10e state (500 Hz), commands and status
    /// on the bus, zero velocity on stale or invalid input.
    Controller(nodes::ControllerArgs),
    /// Run the simulated UR10e (a MuJoCo plant with optional latency, noise and model
    /// mismatch): state at 500 Hz, mocap at 120 Hz, applies joint-velocity commands.
    Sim(nodes::SimArgs),
    /// Hardware bridges onto the bus: a UR10e over RTDE, OptiTrack Motive over NatNet;
    /// each publishes its health on HRC_BRIDGE_STATUS.
    #[command(subcommand)]
    Bridge(bridge::BridgeCommand),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Up(args) => up::run(cli.lcm_url.as_deref(), &args),
        Command::Anova(args) => anova::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Say(args) => talk::say(cli.lcm_url.as_deref(), &args),
        Command::Shell(args) => talk::shell(cli.lcm_url.as_deref(), &args),
        Command::Spy(args) => spy::run(cli.lcm_url.as_deref(), &args),
        Command::Log(cmd) => logs::run(cli.lcm_url.as_deref(), &cmd),
        Command::BusCheck(args) => buscheck::run(cli.lcm_url.as_deref(), &args),
        Command::Predict(args) => predict::run(&args),
        Command::Fidelity(args) => fidelity::run(&args),
        Command::Twin(args) => predict::run_twin_node(cli.lcm_url.as_deref(), &args),
        Command::Reach(args) => reach::run(cli.lcm_url.as_deref(), &args),
        Command::Controller(args) => nodes::run_controller(cli.lcm_url.as_deref(), &args),
        Command::Sim(args) => nodes::run_sim_node(cli.lcm_url.as_deref(), &args),
        Command::Bridge(cmd) => bridge::run(cli.lcm_url.as_deref(), &cmd),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
