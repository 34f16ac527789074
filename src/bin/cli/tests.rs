//! The command line's own checks: help on every flag, and the spellings it accepts.

use clap::CommandFactory;

/// `--help` explains every flag and argument of every command (issue 18: help text on
/// every flag).
#[test]
fn every_argument_of_every_command_has_help() {
    let cli = super::Cli::command();
    let mut missing = Vec::new();
    for command in std::iter::once(&cli).chain(cli.get_subcommands()) {
        for arg in command.get_arguments() {
            let id = arg.get_id().as_str();
            if id != "help" && id != "version" && arg.get_help().is_none() {
                missing.push(format!("{} --{id}", command.get_name()));
            }
        }
    }
    assert!(missing.is_empty(), "arguments without help: {missing:?}");
}

/// `fit` names its run `--out` (the contract) and also `--run`, as the later stages do.
#[test]
fn fit_takes_its_run_as_out_or_run() {
    use clap::Parser;
    for flag in ["--out", "--run"] {
        let cli = super::Cli::try_parse_from(["ingrid-gpu", "fit", "--data", "D", flag, "R"]);
        match cli.map(|c| c.command) {
            Ok(super::Command::Fit(a)) => assert_eq!(a.out, std::path::Path::new("R")),
            _ => panic!("fit {flag} R is not accepted"),
        }
    }
}

/// `execute --robot-base` takes X,Y,Z and an optional yaw; the default is the base the
/// simulated scenes use, and a malformed base is refused while parsing.
#[test]
fn execute_takes_the_robot_base_as_x_y_z_and_yaw() {
    use clap::Parser;
    let base_of = |extra: &[&str]| {
        let args = [&["ingrid-gpu", "execute", "--run", "R"][..], extra].concat();
        match super::Cli::try_parse_from(args).map(|c| c.command) {
            Ok(super::Command::Execute(a)) => Some(a.robot_base),
            _ => None,
        }
    };
    assert_eq!(base_of(&[]), Some(ingrid::robot::RobotBase::default()));
    let turned = base_of(&["--robot-base", "0.4,0.1,0,90"]).unwrap();
    assert_eq!((turned.position_m, turned.yaw_deg), ([0.4, 0.1, 0.0], 90.0));
    assert_eq!(base_of(&["--robot-base", "0.4,0.1"]), None);
}
