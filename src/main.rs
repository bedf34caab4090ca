//! `stork`: the command-line entry to the STORK-GP / STORK-TC library.

mod cli;

use clap::{Parser, Subcommand};

/// Online tactile object classification with spatio-temporal Gaussian process experts.
#[derive(Parser)]
#[command(name = "stork", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// One-step-ahead prediction of a CSV series with a STORK-GP model (the reference protocol).
    Predict(cli::predict::PredictArgs),
    /// The online protocol on the iCub grasp dataset: STORK-TC beside a nearest-class-mean
    /// baseline, mean (sd) over shuffles.
    Evaluate(cli::evaluate::EvaluateArgs),
    /// Replays a bag of grasps through the node's pipeline without DDS: decisions grasp by
    /// grasp, the recorded true label taught after each, a summary at the end.
    Replay(cli::replay::ReplayArgs),
    /// Converts the iCub grasp dataset into a rosbag2 MCAP file (no ROS needed).
    DatasetToBag(cli::replay::DatasetToBagArgs),
    #[cfg(feature = "ros")]
    /// The ROS 2 node: classifies grasps from /joint_states and /tactile_states, learns from
    /// /stork/label (run it in a loopback-only network namespace on shared machines).
    Node(cli::node::NodeArgs),
    #[cfg(feature = "ros")]
    /// Calls a service of a running node (`label`, `list-classes`, `forget-class`,
    /// `save-models`), with DDS Security if asked.
    Call(cli::client::CallArgs),
    #[cfg(feature = "ros")]
    /// Publishes a bag's grasps to a running node with their recorded timing and teaches each
    /// recorded label once the node has decided the grasp.
    Play(cli::client::PlayArgs),
    /// Benchmarks (`regression`: the paper's Table I).
    #[command(subcommand)]
    Bench(cli::bench::BenchCommand),
}

fn main() -> std::process::ExitCode {
    cli::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Predict(args) => cli::predict::run(args),
        Command::Evaluate(args) => cli::evaluate::run(args),
        Command::Bench(cmd) => cli::bench::run(cmd),
        #[cfg(feature = "ros")]
        Command::Node(args) => cli::node::run(args),
        #[cfg(feature = "ros")]
        Command::Call(args) => cli::client::call(args),
        #[cfg(feature = "ros")]
        Command::Play(args) => cli::client::play_bag(args),
        Command::Replay(args) => cli::replay::run(args),
        Command::DatasetToBag(args) => cli::replay::dataset_to_bag(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
