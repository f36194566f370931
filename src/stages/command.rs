//! `kind = "command"`: any shell command with declared deps and outs, so users can put their
//! own scripts in the DAG.

use lfdpipe_pipeline::{KindDoc, ParamDecl, StageResultExt};
use lfdpipe_pipeline::{Stage, StageContext, StageError};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::process::{Command as Process, Stdio};

pub struct Command;

/// How much of a failed command's output to show in the error.
const TAIL_BYTES: u64 = 2000;

impl Stage for Command {
    fn kind(&self) -> &'static str {
        "command"
    }
    fn version(&self) -> u32 {
        1
    }
    fn summary(&self) -> &'static str {
        "run `cmd` with `sh -c` in the pipeline's directory; ${param} is replaced by the stage's params"
    }
    fn params(&self) -> &'static [ParamDecl] {
        &[]
    }
    fn doc(&self) -> KindDoc {
        KindDoc {
            deps: "the files, directories or globs the command reads (a change to any reruns it)",
            outs: "the files or directories the command writes; each must exist when it exits",
            other_params: Some("any: each `${name}` in `cmd` is replaced by the value of param `name`"),
        }
    }
    fn takes_cmd(&self) -> bool {
        true
    }

    fn run(&self, ctx: &StageContext) -> Result<(), StageError> {
        let cmd = ctx.cmd.ok_or("a command stage needs `cmd`")?;
        let log = File::create(ctx.log)
            .map_err(|e| StageError::caused_by(e).context(format!("cannot create log {}", ctx.log.display())))?;
        let log_err = log.try_clone().in_file(ctx.log)?;
        let exe = std::env::current_exe()
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_else(|_| "lfdpipe".into());
        ctx.progress.message(&format!("sh -c {}", shorten(cmd, 60)));
        let mut child = Process::new("sh");
        child
            .arg("-c")
            .arg(cmd)
            .current_dir(ctx.dir)
            .env("LFDPIPE", &exe)
            .env("LFDPIPE_STAGE", ctx.name)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log_err);
        kill_with_parent(&mut child);
        let status = child
            .status()
            .map_err(|e| StageError::caused_by(e).context("cannot start `sh`"))?;
        if status.success() {
            return Ok(());
        }
        let code = status
            .code()
            .map(|c| format!("exit status {c}"))
            .unwrap_or_else(|| "a signal".into());
        Err(StageError::new(format!(
            "command `{}` failed with {code}{}\n  full log: {}",
            shorten(cmd, 120),
            tail(ctx.log)
                .map(|t| format!("; its last output:\n{t}"))
                .unwrap_or_default(),
            ctx.log.display()
        )))
    }
}

fn shorten(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

fn tail(path: &std::path::Path) -> Option<String> {
    let mut f = File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(TAIL_BYTES))).ok()?;
    let mut s = String::new();
    f.read_to_string(&mut s).ok()?;
    let s = s.trim_end();
    (!s.is_empty()).then(|| s.lines().map(|l| format!("    {l}")).collect::<Vec<_>>().join("\n"))
}

/// A command must not outlive an lfdpipe that was killed: it would go on writing outputs
/// that no record vouches for.
#[cfg(target_os = "linux")]
fn kill_with_parent(cmd: &mut Process) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe and touches only the child's own state.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn kill_with_parent(_cmd: &mut Process) {}
