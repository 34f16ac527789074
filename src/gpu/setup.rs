//! Set-up on a fresh machine: where no GPU adapter is found, Mesa's lavapipe (software Vulkan,
//! runs on any CPU) is installed with the system's package manager, saying so, and the device
//! is opened again. README's two commands (the demo and the tests) are a newcomer's first; on a
//! fresh Debian or Ubuntu machine with only Rust they failed for want of a Vulkan driver.
//! `.ci/run` calls the same set-up (`ingrid-gpu setup`).
//!
//! Never where the user asked for a particular adapter (`WGPU_ADAPTER_NAME`: that adapter is
//! missing, not a driver), nor with `INGRID_NO_INSTALL=1`, nor without `apt-get`.

use std::process::Command;
use std::sync::Mutex;

/// The Debian / Ubuntu packages of Mesa's lavapipe and the Vulkan loader.
pub const LAVAPIPE_PACKAGES: [&str; 2] = ["mesa-vulkan-drivers", "libvulkan1"];

/// Set to 1 to never install anything.
pub const NO_INSTALL_ENV: &str = "INGRID_NO_INSTALL";

/// Whether this process already tried (one try per process: tests open many devices).
static TRIED: Mutex<bool> = Mutex::new(false);

/// Whether a missing adapter may be fixed by installing lavapipe here.
pub fn may_install() -> bool {
    std::env::var_os("WGPU_ADAPTER_NAME").is_none()
        && std::env::var(NO_INSTALL_ENV).map_or(true, |v| v != "1")
        && cfg!(target_os = "linux")
        && Command::new("apt-get").arg("--version").output().is_ok()
}

/// Why lavapipe could not be installed.
#[derive(Debug, thiserror::Error)]
pub enum InstallError {
    #[error("the install was already tried in this run")]
    AlreadyTried,
    #[error("could not run {program}: {error}")]
    CannotRun {
        program: String,
        error: std::io::Error,
    },
    #[error("`{command}` failed ({status})")]
    Failed {
        command: String,
        status: std::process::ExitStatus,
    },
}

/// Installs `LAVAPIPE_PACKAGES` with apt-get (through sudo when not root), once per process,
/// telling stderr what it runs. `Err` says why it could not.
pub fn install_lavapipe() -> Result<(), InstallError> {
    let mut tried = TRIED.lock().unwrap_or_else(|e| e.into_inner());
    if *tried {
        return Err(InstallError::AlreadyTried);
    }
    *tried = true;
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    // through `env`: sudo resets the environment, and apt must not stop to ask
    let run = |args: &[&str]| -> Result<(), InstallError> {
        let mut line = vec!["env", "DEBIAN_FRONTEND=noninteractive"];
        line.extend(args);
        if !root {
            line.insert(0, "sudo");
        }
        eprintln!("  $ {}", line.join(" "));
        let status = Command::new(line[0])
            .args(&line[1..])
            .status()
            .map_err(|error| InstallError::CannotRun {
                program: line[0].into(),
                error,
            })?;
        if status.success() {
            Ok(())
        } else {
            Err(InstallError::Failed {
                command: args.join(" "),
                status,
            })
        }
    };
    eprintln!(
        "no GPU adapter found: installing Mesa's lavapipe (software Vulkan) with apt-get ({}; set {NO_INSTALL_ENV}=1 to never do this)",
        LAVAPIPE_PACKAGES.join(", ")
    );
    run(&["apt-get", "update", "-qq"])?;
    let mut install = vec!["apt-get", "install", "-y", "-qq"];
    install.extend(LAVAPIPE_PACKAGES);
    run(&install)
}
