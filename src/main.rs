//! `hrc-engine`: the command line of `hrc`. It parses arguments and calls into the
//! crates; every subcommand lives in its own module. Users run `hrc` (the launcher,
//! `src/launcher.rs`), which finds the native libraries and then runs this binary.
//!
//! - `up`: `hrc up`, the whole cell in one process on one bus;
//! - `voice`: `hrc voice` (decision layer, skill endpoint and speech as one node) and
//!   `hrc operator` (the scripted operator on its own);
//! - `status`: `hrc status`, the nodes on the bus with their health;
//! - `keys`: `hrc key new` (the cell key) and `hrc signer new` (a local Alexa-style
//!   signer);
//! - `talk`: the text channel, `hrc say` and `hrc shell`;
//! - `experiment`: `hrc experiment`, the paper's comparative experiment in the twin;
//! - `anova`: `hrc anova`, single-factor ANOVA from samples or group summaries;
//! - `spy`: `hrc spy`, lcm-spy with the project's types;
//! - `logs`: `hrc log record|play|dump|export`;
//! - `buscheck`: `hrc bus-check`, latency and loss of the two fast streams;
//! - `nodes`: `hrc controller` and `hrc sim`, and loading the configuration, the job and
//!   the scene;
//! - `reach`: `hrc reach`, the control layer end to end on one position task;
//! - `predict`: `hrc predict` (the prediction module offline) and `hrc twin`;
//! - `fidelity`: `hrc fidelity`, how well the twin predicts the simulated robot;
//! - `validate`: `hrc validate`, every motion of a recorded run predicted again and
//!   compared with the log;
//! - `calibrate`: `hrc calibrate`, the twin's model of the robot fitted to a log;
//! - `bridge`: `hrc bridge ur` and `hrc bridge natnet`, the hardware bridges;
//! - `shellinfo`: `hrc completions` and `hrc man`, and `hrc setup` when it reaches the
//!   engine (it hands it to the launcher);
//! - `setup_args`: the arguments of `hrc setup`, shared with the launcher;
//! - `bus`: what every command shares: the bus, the cell key, Ctrl-C, and one node run
//!   on its own;
//! - `shipped`: the scenario files built into the binary;
//! - `progress`: progress of long runs on standard error (a bar, or plain lines);
//! - `logging`: the log subscriber on standard error (`-q`, `-v`, `RUST_LOG`).

mod anova;
mod bridge;
mod bus;
mod buscheck;
mod calibrate;
mod experiment;
mod fidelity;
mod keys;
mod logging;
mod logs;
mod nodes;
mod predict;
mod progress;
mod reach;
mod setup_args;
mod shellinfo;
mod shipped;
mod spy;
mod status;
mod talk;
mod up;
mod validate;
mod voice;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

include!(concat!(env!("OUT_DIR"), "/lcm_schemas.rs"));

/// A UR10e that talks back: CBF-QP control, MuJoCo-twin prediction and voice dialog,
/// all over one LCM bus.
#[derive(Debug, Parser)]
#[command(name = "hrc", version, about, long_about = None)]
struct Cli {
    #[command(flatten)]
    global: bus::Global,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole cell in one process: the robot (simulated, or a UR10e over RTDE),
    /// the mocap (simulated, or Motive over NatNet), controller, twin, decision layer,
    /// Alexa skill endpoint and speech, on the embedded paper job. `--scripted` adds a
    /// simulated operator that talks to the endpoint over HTTP.
    Up(up::UpArgs),
    /// Run the voice layer on its own: the decision layer, the Alexa skill endpoint, the
    /// text channel's requests and the speech sink, for a cell whose other nodes run
    /// elsewhere on the bus.
    Voice(voice::VoiceArgs),
    /// Run the scripted operator on its own against a voice endpoint (`hrc voice` or
    /// `hrc up`): it starts the job and answers the robot until the job ends.
    Operator(voice::OperatorArgs),
    /// List the nodes on the bus with their health, rates and counters.
    Status(status::StatusArgs),
    /// Make a cell key (`hrc key new FILE`).
    #[command(subcommand)]
    Key(keys::KeyCommand),
    /// Make a local Alexa-style signer for `hrc operator` that `hrc voice --local-signer`
    /// trusts (`hrc signer new DIR`).
    #[command(subcommand)]
    Signer(keys::SignerCommand),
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
    /// Validate the twin against a recorded run: every motion episode of an LCM log
    /// predicted again from the logged state at its start and compared with what the log
    /// shows happened (reached and when, clearances, final error, tool-path RMS).
    Validate(validate::ValidateArgs),
    /// Fit the twin's model of the robot (command latency, joint damping; the link masses
    /// are reported as not identifiable) to a recorded run by replaying its commands;
    /// check it on a held-out part of the log and write a calibration file for
    /// --calibration.
    Calibrate(calibrate::CalibrateArgs),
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
    /// Print the completion script for a shell (`hrc completions bash > /etc/bash_completion.d/hrc`).
    Completions(shellinfo::CompletionsArgs),
    /// Print the manual page hrc(1), or write it and one page per subcommand into a directory.
    Man(shellinfo::ManArgs),
    /// Install the MuJoCo and LCM copies built into hrc into the data directory (or
    /// --dir DIR), so that hrc runs without a build tree; done by the launcher.
    Setup(shellinfo::SetupArgs),
}

/// `hrc --version`: this build, and the native libraries it runs on (MuJoCo as loaded,
/// LCM as provisioned by the build).
fn version() -> &'static str {
    let loaded = hrc_twin::loaded_mujoco_version();
    let mujoco = if loaded == hrc_twin::MUJOCO_VERSION {
        loaded
    } else {
        format!("{loaded} loaded, but this build needs {}", hrc_twin::MUJOCO_VERSION)
    };
    let text = format!("{} (MuJoCo {mujoco}, LCM {})", env!("CARGO_PKG_VERSION"), hrc_native::LCM_VERSION);
    // Once per process, for clap's 'static text.
    Box::leak(text.into_boxed_str())
}

fn main() {
    let matches = Cli::command().version(version()).get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let g = &cli.global;
    if let Err(e) = logging::init(g.verbose, g.quiet) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
    let url = g.lcm_url.as_deref();
    let result = match cli.command {
        Command::Up(args) => up::run(g, &args),
        Command::Voice(args) => voice::run_voice(g, &args),
        Command::Operator(args) => voice::run_operator(g, &args),
        Command::Status(args) => status::run(g, &args),
        Command::Key(cmd) => keys::run_key(&cmd),
        Command::Signer(cmd) => keys::run_signer(&cmd),
        Command::Anova(args) => anova::run(&args),
        Command::Experiment(args) => experiment::run(&args, g.quiet > g.verbose),
        Command::Say(args) => talk::say(g, &args),
        Command::Shell(args) => talk::shell(g, &args),
        Command::Spy(args) => spy::run(url, &args),
        Command::Log(cmd) => logs::run(url, &cmd, g.quiet > g.verbose),
        Command::BusCheck(args) => buscheck::run(url, &args),
        Command::Predict(args) => predict::run(&args),
        Command::Fidelity(args) => fidelity::run(&args, g.quiet > g.verbose),
        Command::Validate(args) => validate::run(&args, g.quiet > g.verbose),
        Command::Calibrate(args) => calibrate::run(&args, g.quiet > g.verbose),
        Command::Twin(args) => predict::run_twin_node(g, &args),
        Command::Reach(args) => reach::run(g, &args),
        Command::Controller(args) => nodes::run_controller(g, &args),
        Command::Sim(args) => nodes::run_sim_node(g, &args),
        Command::Bridge(cmd) => bridge::run(g, &cmd),
        Command::Completions(args) => shellinfo::completions(&args),
        Command::Man(args) => shellinfo::man(&args),
        Command::Setup(args) => shellinfo::setup(&args),
    };
    if let Err(e) = result {
        // The libraries name a cause in their own message and also return it as `source()`;
        // the chain is printed with each text once.
        eprintln!("error: {}", hrc_cell::harness::error_chain(e.as_ref()));
        std::process::exit(1);
    }
}
