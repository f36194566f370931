//! `cargo bench --bench noop_vs_dvc`: lfdpipe against DVC on the same workspace (by default
//! 5,000 files, 1 GiB, in 10 directories; 10 stages reading one directory each plus a final
//! stage over their outputs).
//!
//! Measured in one run:
//! - the cold first run of each tool (every dep file hashed, every stage run);
//! - the no-op run (nothing changed, the stat caches answer every file), median of 5;
//! - cold hashing throughput: lfdpipe with an empty cache, against plain reads of the same
//!   files from Rust (1 and 2 threads), read + BLAKE3 in-process, and `b3sum` if installed.
//!
//! Every file is in the page cache in all of these (caches cannot be dropped here), so the
//! numbers are CPU and syscall costs, not disk costs.
//!
//! Environment:
//! - `LFDPIPE_BENCH_DIR`: scratch directory (kept; its `ws/` is recreated). Default: a temp
//!   directory in /tmp, removed at the end.
//! - `LFDPIPE_BENCH_FILES` (default 5000), `LFDPIPE_BENCH_BYTES` (total, default 1 GiB).
//! - `LFDPIPE_BENCH_VENV`: where DVC is installed from PyPI when `dvc` is not on PATH
//!   (default `~/.cache/lfdpipe-bench-venv`, reused when present).
//! - `LFDPIPE_BENCH_NO_DVC=1`: measure lfdpipe only.
//!
//! The summary is printed as markdown and written as JSON to
//! `<target dir>/bench-noop-vs-dvc.json`.

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use serde_json::{json, Value};
use std::fs::{self, File};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The binary under test, built by cargo with the bench (release) profile.
const LFDPIPE: &str = env!("CARGO_BIN_EXE_lfdpipe");
const PARTS: usize = 10;
const NOOP_RUNS: usize = 5;
/// Repetitions of each throughput measurement (the median is reported).
const REPEATS: usize = 3;
/// lfdpipe trusts a stat-cache entry only when the file is more than 2 s older than the moment
/// it was hashed; waiting this long before the warm-up makes every entry it writes trusted.
const RACY_WAIT: Duration = Duration::from_millis(2_500);
const GIB: f64 = (1u64 << 30) as f64;
/// The buffer lfdpipe streams files through (crates/pipeline/src/digest.rs), used for the in-process
/// read + BLAKE3 ceiling so it does the same syscalls.
const HASH_BUF: usize = 256 << 10;

fn main() {
    let settings = Settings::from_env();
    let ws = settings.base.join("ws");
    println!(
        "lfdpipe vs DVC: {} files, {:.2} GiB, in {}",
        settings.files,
        settings.total_bytes as f64 / GIB,
        ws.display()
    );
    println!("lfdpipe: {LFDPIPE}");

    // DVC first: its install can take minutes, and the data should be fresh when timed.
    let dvc = if settings.skip_dvc {
        Err("skipped (LFDPIPE_BENCH_NO_DVC is set)".to_string())
    } else {
        Dvc::find_or_install(&settings.venv)
    };
    match &dvc {
        Ok(d) => println!("DVC: {} ({})", d.version, d.exe.display()),
        Err(why) => {
            println!("DVC could not be installed or found: {why}\n  reporting lfdpipe only")
        }
    }

    let data = step("generating data", || {
        generate_data(&ws, settings.files, settings.total_bytes)
    });
    write_lfdpipe_pipeline(&ws);
    let dvc = dvc.and_then(|d| {
        write_dvc_pipeline(&ws);
        d.init_repo(&ws).map(|()| d)
    });
    if let Err(why) = &dvc {
        println!("  DVC unavailable: {why}");
    }
    let dvc = dvc.ok();
    // Write the generated data back now, so disk writeback does not run during the timings.
    step("sync", || run_quiet(Command::new("sync")));

    let mut notes = Vec::new();
    let meter = CpuMeter::start();
    let cold = measure_cold(&ws, dvc.as_ref(), &mut notes);
    let noop = measure_noop(&ws, dvc.as_ref(), &mut notes);
    check_outputs_agree(&ws, dvc.is_some(), data.paths.len(), &mut notes);
    let hashing = measure_hashing(&ws, &settings.base, &data, &cold, &mut notes);
    let load = meter.stop();

    let summary = Summary {
        settings: &settings,
        data: &data,
        dvc_version: dvc.as_ref().map(|d| d.version.clone()),
        cold,
        noop,
        hashing,
        load,
        notes,
    };
    summary.print();
    summary.write_json();
}

// ---------------------------------------------------------------------------------------------
// Settings

struct Settings {
    files: usize,
    total_bytes: u64,
    base: PathBuf,
    venv: PathBuf,
    skip_dvc: bool,
    /// Keeps a default scratch directory alive until the end (dropping it removes it).
    _scratch: Option<tempfile::TempDir>,
}

impl Settings {
    fn from_env() -> Self {
        let files = env_number("LFDPIPE_BENCH_FILES", 5_000) as usize;
        assert!(
            files >= PARTS,
            "LFDPIPE_BENCH_FILES must be at least {PARTS} (one file per directory)"
        );
        let total_bytes = env_number("LFDPIPE_BENCH_BYTES", 1 << 30);
        let (base, scratch) = match std::env::var_os("LFDPIPE_BENCH_DIR") {
            Some(dir) => (PathBuf::from(dir), None),
            None => {
                let t = tempfile::Builder::new()
                    .prefix("lfdpipe-bench-")
                    .tempdir_in("/tmp")
                    .expect("cannot create a scratch directory in /tmp");
                (t.path().to_path_buf(), Some(t))
            }
        };
        let venv = std::env::var_os("LFDPIPE_BENCH_VENV")
            .map(PathBuf::from)
            .unwrap_or_else(|| home().join(".cache/lfdpipe-bench-venv"));
        Settings {
            files,
            total_bytes,
            base,
            venv,
            skip_dvc: std::env::var_os("LFDPIPE_BENCH_NO_DVC").is_some_and(|v| v != "0"),
            _scratch: scratch,
        }
    }
}

fn env_number(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .replace('_', "")
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v} is not a whole number")),
        Err(_) => default,
    }
}

fn home() -> PathBuf {
    std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp"))
}

// ---------------------------------------------------------------------------------------------
// Data and pipelines

struct Dataset {
    /// Every data file, absolute.
    paths: Vec<PathBuf>,
    total_bytes: u64,
}

/// xorshift64*: incompressible bytes at memory speed, so generation does not dominate the run
/// (and no filesystem or tool gets to deduplicate or compress anything).
struct XorShift(u64);

impl XorShift {
    fn fill(&mut self, buf: &mut [u8]) {
        let mut chunks = buf.chunks_exact_mut(8);
        for c in &mut chunks {
            c.copy_from_slice(&self.next().to_le_bytes());
        }
        let rest = chunks.into_remainder();
        let last = self.next().to_le_bytes();
        rest.copy_from_slice(&last[..rest.len()]);
    }

    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

/// `files` files totalling exactly `total` bytes, spread over `data/part0..part9`. The
/// workspace is recreated so that nothing from an earlier run (caches, outputs) survives.
fn generate_data(ws: &Path, files: usize, total: u64) -> Dataset {
    if ws.exists() {
        fs::remove_dir_all(ws).unwrap_or_else(|e| panic!("cannot remove the old workspace {}: {e}", ws.display()));
    }
    let base = total / files as u64;
    let extra = (total % files as u64) as usize; // the first `extra` files get one more byte
    let mut buf = vec![0u8; base as usize + 1];
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let mut paths = Vec::with_capacity(files);
    for part in 0..PARTS {
        let dir = ws.join(format!("data/part{part}"));
        fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    }
    for i in 0..files {
        let len = base as usize + usize::from(i < extra);
        rng.fill(&mut buf[..len]);
        let path = ws.join(format!("data/part{}/f{i:05}.bin", i % PARTS));
        fs::write(&path, &buf[..len]).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
        paths.push(path);
    }
    for dir in ["out/lfd", "out/dvc"] {
        fs::create_dir_all(ws.join(dir)).expect("cannot create the output directories");
    }
    Dataset {
        paths,
        total_bytes: total,
    }
}

/// The commands are the same for both tools; only the output directory differs, so both can
/// share one workspace (same files, same inodes, same page cache).
fn count_cmd(part: usize, out: &str) -> String {
    format!("ls data/part{part} | wc -l > {out}/count{part}.txt")
}

fn count_outs(out: &str) -> Vec<String> {
    (0..PARTS).map(|p| format!("{out}/count{p}.txt")).collect()
}

fn total_cmd(out: &str) -> String {
    format!(
        "cat {} | awk '{{s += $1}} END {{print s}}' > {out}/total.txt",
        count_outs(out).join(" ")
    )
}

/// A string both TOML and YAML read back unchanged: JSON's quoting is valid in both for ASCII.
fn quoted(s: &str) -> String {
    serde_json::to_string(s).expect("a string always serialises")
}

fn write_lfdpipe_pipeline(ws: &Path) {
    let out = "out/lfd";
    let mut toml = String::from("# Written by benches/noop_vs_dvc.rs\n");
    for p in 0..PARTS {
        toml += &format!(
            "\n[stages.count{p}]\nkind = \"command\"\ncmd = {}\ndeps = [\"data/part{p}\"]\nouts = [\"{out}/count{p}.txt\"]\n",
            quoted(&count_cmd(p, out))
        );
    }
    let deps: Vec<String> = count_outs(out).iter().map(|o| quoted(o)).collect();
    toml += &format!(
        "\n[stages.total]\nkind = \"command\"\ncmd = {}\ndeps = [{}]\nouts = [\"{out}/total.txt\"]\n",
        quoted(&total_cmd(out)),
        deps.join(", ")
    );
    fs::write(ws.join("lfdpipe.toml"), toml).expect("cannot write lfdpipe.toml");
}

fn write_dvc_pipeline(ws: &Path) {
    let out = "out/dvc";
    let mut yaml = String::from("# Written by benches/noop_vs_dvc.rs\nstages:\n");
    for p in 0..PARTS {
        yaml += &format!(
            "  count{p}:\n    cmd: {}\n    deps:\n      - data/part{p}\n    outs:\n      - {out}/count{p}.txt\n",
            quoted(&count_cmd(p, out))
        );
    }
    yaml += &format!("  total:\n    cmd: {}\n    deps:\n", quoted(&total_cmd(out)));
    for o in count_outs(out) {
        yaml += &format!("      - {o}\n");
    }
    yaml += &format!("    outs:\n      - {out}/total.txt\n");
    fs::write(ws.join("dvc.yaml"), yaml).expect("cannot write dvc.yaml");
}

// ---------------------------------------------------------------------------------------------
// Running the tools

/// One `lfdpipe run --json`, timed from process start to exit.
struct LfdRun {
    wall_s: f64,
    /// What lfdpipe itself reports (excludes process start-up and exit).
    reported_s: f64,
    files_hashed: u64,
    /// (stage, status)
    statuses: Vec<(String, String)>,
}

impl LfdRun {
    fn all(&self, status: &str) -> bool {
        self.statuses.iter().all(|(_, s)| s == status)
    }

    fn describe(&self) -> String {
        let list: Vec<String> = self.statuses.iter().map(|(n, s)| format!("{n}={s}")).collect();
        format!("files_hashed={} [{}]", self.files_hashed, list.join(" "))
    }
}

fn run_lfdpipe(ws: &Path, cache: Option<&Path>) -> LfdRun {
    let mut cmd = Command::new(LFDPIPE);
    cmd.current_dir(ws)
        .args(["run", "lfdpipe.toml", "--json"])
        .env_remove("LFDPIPE_CACHE");
    if let Some(c) = cache {
        cmd.arg("--cache").arg(c);
    }
    let (out, wall_s) = timed(&mut cmd);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "lfdpipe run failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("lfdpipe run --json did not print one JSON object ({e}):\n{stdout}"));
    let statuses = v["stages"]
        .as_array()
        .expect("lfdpipe --json output has no `stages` array")
        .iter()
        .map(|s| {
            let field = |k: &str| s[k].as_str().unwrap_or("?").to_string();
            (field("name"), field("status"))
        })
        .collect();
    LfdRun {
        wall_s,
        reported_s: v["seconds"].as_f64().unwrap_or(f64::NAN),
        files_hashed: v["files_hashed"].as_u64().unwrap_or(u64::MAX),
        statuses,
    }
}

struct Dvc {
    exe: PathBuf,
    version: String,
}

/// One `dvc repro`, timed from process start to exit.
struct DvcRun {
    wall_s: f64,
    stages_ran: usize,
    up_to_date: bool,
}

impl Dvc {
    /// `dvc` from PATH, else from the bench venv, else installed into the bench venv from PyPI.
    fn find_or_install(venv: &Path) -> Result<Dvc, String> {
        let venv_dvc = venv.join("bin/dvc");
        for exe in [PathBuf::from("dvc"), venv_dvc.clone()] {
            if let Some(d) = Dvc::probe(exe) {
                return Ok(d);
            }
        }
        step("installing DVC from PyPI (once; reused from then on)", || {
            install_dvc(venv)
        })?;
        Dvc::probe(venv_dvc).ok_or_else(|| format!("installed into {} but `dvc --version` still fails", venv.display()))
    }

    fn probe(exe: PathBuf) -> Option<Dvc> {
        let out = Dvc::command_for(&exe)
            .arg("--version")
            .stdin(Stdio::null())
            .output()
            .ok()?;
        let version = String::from_utf8_lossy(&out.stdout).trim().to_string();
        (out.status.success() && !version.is_empty()).then_some(Dvc { exe, version })
    }

    /// DVC with its telemetry off (the update check is turned off in the repo's config by
    /// `init_repo`): this machine reaches no server but the package registries, and a network
    /// wait must not be counted as DVC's work.
    fn command_for(exe: &Path) -> Command {
        let mut c = Command::new(exe);
        c.env("DVC_NO_ANALYTICS", "1");
        c
    }

    fn command(&self, ws: &Path) -> Command {
        let mut c = Dvc::command_for(&self.exe);
        c.current_dir(ws);
        c
    }

    /// A git repository with DVC in it: the usual setup (DVC also offers `--no-scm`).
    fn init_repo(&self, ws: &Path) -> Result<(), String> {
        let git = |args: &[&str]| {
            let mut c = Command::new("git");
            c.current_dir(ws).args(args);
            run_checked(&mut c, "git")
        };
        git(&["init", "-q"])?;
        git(&["config", "user.email", "bench@example.invalid"])?;
        git(&["config", "user.name", "lfdpipe bench"])?;
        // Only the tool's own state is ignored; data stays visible to DVC as in a real repo.
        fs::write(ws.join(".gitignore"), "/.lfdpipe/\n/out/lfd/\n")
            .map_err(|e| format!("cannot write .gitignore: {e}"))?;
        let dvc = |args: &[&str]| {
            let mut c = self.command(ws);
            c.args(args);
            run_checked(&mut c, "dvc")
        };
        dvc(&["init", "-q"])?;
        dvc(&["config", "core.analytics", "false"])?;
        dvc(&["config", "core.check_update", "false"])?;
        Ok(())
    }

    fn repro(&self, ws: &Path) -> Result<DvcRun, String> {
        let (out, wall_s) = timed(self.command(ws).arg("repro"));
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        if !out.status.success() {
            return Err(format!("dvc repro failed ({}):\n{text}", out.status));
        }
        Ok(DvcRun {
            wall_s,
            stages_ran: text.matches("Running stage").count(),
            up_to_date: text.to_lowercase().contains("up to date"),
        })
    }
}

fn install_dvc(venv: &Path) -> Result<(), String> {
    let log_path = venv.with_extension("install.log");
    if !venv.join("bin/python").exists() {
        let mut c = Command::new("python3");
        c.arg("-m").arg("venv").arg(venv);
        run_checked(&mut c, "python3 -m venv")?;
    }
    println!("  pip install dvc (log: {})", log_path.display());
    let log = File::create(&log_path).map_err(|e| format!("{}: {e}", log_path.display()))?;
    let log_err = log.try_clone().map_err(|e| e.to_string())?;
    let status = Command::new(venv.join("bin/python"))
        .args(["-m", "pip", "install", "--disable-pip-version-check", "dvc"])
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log_err)
        .status()
        .map_err(|e| format!("cannot start pip: {e}"))?;
    if status.success() {
        return Ok(());
    }
    let text = fs::read_to_string(&log_path).unwrap_or_default();
    let tail: Vec<&str> = text.lines().rev().take(15).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    Err(format!("pip install dvc failed ({status}):\n{}", tail.join("\n")))
}

fn timed(cmd: &mut Command) -> (Output, f64) {
    cmd.stdin(Stdio::null());
    let started = Instant::now();
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", cmd.get_program()));
    (out, started.elapsed().as_secs_f64())
}

fn run_checked(cmd: &mut Command, what: &str) -> Result<(), String> {
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    if out.status.success() {
        return Ok(());
    }
    Err(format!(
        "{what} {:?} failed ({}): {}{}",
        cmd.get_args().collect::<Vec<_>>(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    ))
}

fn run_quiet(mut cmd: Command) {
    if let Err(e) = run_checked(&mut cmd, "command") {
        println!("  (ignored) {e}");
    }
}

/// Run `f`, printing what it is and how long it took.
fn step<T>(what: &str, f: impl FnOnce() -> T) -> T {
    println!("• {what}…");
    let started = Instant::now();
    let v = f();
    println!("  done in {:.2} s", started.elapsed().as_secs_f64());
    v
}

// ---------------------------------------------------------------------------------------------
// Measurements

struct Cold {
    lfd: LfdRun,
    dvc: Option<Result<DvcRun, String>>,
}

fn measure_cold(ws: &Path, dvc: Option<&Dvc>, notes: &mut Vec<String>) -> Cold {
    let lfd = step("lfdpipe cold first run", || run_lfdpipe(ws, None));
    println!("  {:.3} s, {}", lfd.wall_s, lfd.describe());
    if !lfd.all("ran") {
        notes.push(format!("lfdpipe cold run: not every stage ran: {}", lfd.describe()));
    }
    let dvc = dvc.map(|d| {
        let r = step("dvc repro, cold first run", || d.repro(ws));
        match &r {
            Ok(r) => {
                println!("  {:.3} s, {} stage(s) ran", r.wall_s, r.stages_ran);
                if r.stages_ran != PARTS + 1 {
                    notes.push(format!(
                        "dvc cold run: {} stage(s) ran, expected {}",
                        r.stages_ran,
                        PARTS + 1
                    ));
                }
            }
            Err(e) => notes.push(format!("dvc cold run failed: {e}")),
        }
        r
    });
    Cold { lfd, dvc }
}

struct Noop {
    warmup_lfd: LfdRun,
    warmup_dvc: Option<Result<DvcRun, String>>,
    lfd: Vec<LfdRun>,
    dvc: Vec<DvcRun>,
}

fn measure_noop(ws: &Path, dvc: Option<&Dvc>, notes: &mut Vec<String>) -> Noop {
    // Nothing may be trusted by lfdpipe's stat cache until it is 2 s old; the warm-up after
    // the wait rehashes what the cold run could not trust, so the timed runs hash nothing.
    println!(
        "• waiting {:.1} s (lfdpipe's racy-clean window)",
        RACY_WAIT.as_secs_f64()
    );
    std::thread::sleep(RACY_WAIT);
    let warmup_lfd = run_lfdpipe(ws, None);
    println!(
        "• lfdpipe warm-up no-op run: {:.3} s, files_hashed={}",
        warmup_lfd.wall_s, warmup_lfd.files_hashed
    );
    let warmup_dvc = dvc.map(|d| d.repro(ws));
    if let Some(Ok(r)) = &warmup_dvc {
        println!("• dvc warm-up no-op run: {:.3} s", r.wall_s);
    }
    let dvc = dvc.filter(|_| matches!(warmup_dvc, Some(Ok(_))));
    let (mut lfd, mut dvc_runs) = (Vec::new(), Vec::new());
    // Interleaved, so drift in the machine's speed touches both tools alike.
    for i in 0..NOOP_RUNS {
        let l = run_lfdpipe(ws, None);
        if !l.all("cached") || l.files_hashed != 0 {
            notes.push(format!("lfdpipe no-op run {}: {}", i + 1, l.describe()));
        }
        let mut line = format!("• no-op run {}: lfdpipe {:.3} s", i + 1, l.wall_s);
        lfd.push(l);
        if let Some(d) = dvc {
            match d.repro(ws) {
                Ok(r) => {
                    if r.stages_ran != 0 || !r.up_to_date {
                        notes.push(format!(
                            "dvc no-op run {}: {} stage(s) ran, up to date: {}",
                            i + 1,
                            r.stages_ran,
                            r.up_to_date
                        ));
                    }
                    line += &format!(", dvc {:.3} s", r.wall_s);
                    dvc_runs.push(r);
                }
                Err(e) => notes.push(format!("dvc no-op run {} failed: {e}", i + 1)),
            }
        }
        println!("{line}");
    }
    Noop {
        warmup_lfd,
        warmup_dvc,
        lfd,
        dvc: dvc_runs,
    }
}

/// Both pipelines count the same files: a cheap check that the comparison is like for like.
fn check_outputs_agree(ws: &Path, with_dvc: bool, files: usize, notes: &mut Vec<String>) {
    let read = |out: &str| {
        fs::read_to_string(ws.join(out).join("total.txt"))
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|e| format!("unreadable ({e})"))
    };
    let lfd = read("out/lfd");
    if lfd != files.to_string() {
        notes.push(format!("lfdpipe's total.txt says {lfd}, expected {files}"));
    }
    if with_dvc && read("out/dvc") != lfd {
        notes.push(format!("dvc's total.txt says {}, lfdpipe's {lfd}", read("out/dvc")));
    }
}

/// One row of the throughput table.
struct Rate {
    what: String,
    /// Median over the repetitions.
    seconds: f64,
}

fn measure_hashing(ws: &Path, base: &Path, data: &Dataset, cold: &Cold, notes: &mut Vec<String>) -> Vec<Rate> {
    println!("• cold hashing throughput ({REPEATS} repetitions each, files in the page cache)");
    let mut rates = Vec::new();
    let mut push = |what: String, seconds: f64| {
        println!(
            "  {what}: {seconds:.3} s ({:.2} GiB/s)",
            data.total_bytes as f64 / GIB / seconds
        );
        rates.push(Rate { what, seconds });
    };
    for threads in [1, 2] {
        push(
            format!("read only, Rust, {threads} thread(s)"),
            median_of(|| read_all(&data.paths, threads, false)),
        );
    }
    for threads in [1, 2] {
        push(
            format!("read + BLAKE3 in-process, {threads} thread(s)"),
            median_of(|| read_all(&data.paths, threads, true)),
        );
    }
    // A fresh --cache has neither a stat cache nor action records: every file is hashed and
    // every stage runs (the stage commands take a few ms of this).
    let mut k = 0;
    let lfd = median_of(|| {
        k += 1;
        let cache = base.join(format!("cold-cache-{k}"));
        let _ = fs::remove_dir_all(&cache);
        let r = run_lfdpipe(ws, Some(&cache));
        if r.files_hashed != data.paths.len() as u64 {
            notes.push(format!(
                "lfdpipe with a fresh --cache hashed {} files, expected {}",
                r.files_hashed,
                data.paths.len()
            ));
        }
        let _ = fs::remove_dir_all(&cache);
        r.wall_s
    });
    push("lfdpipe run, empty cache (fresh --cache DIR)".into(), lfd);
    push("lfdpipe run, cold first run (above)".into(), cold.lfd.wall_s);
    if let Some(Ok(d)) = &cold.dvc {
        push("dvc repro, cold first run (MD5)".into(), d.wall_s);
    }
    match b3sum_version() {
        Some(v) => {
            for (label, threads) in [("1 thread", Some(1)), ("default threads", None)] {
                push(format!("{v}, {label}"), median_of(|| b3sum(ws, data, threads)));
            }
        }
        None => println!("  b3sum is not installed: skipped (cargo install b3sum)"),
    }
    rates
}

fn median_of(mut f: impl FnMut() -> f64) -> f64 {
    let mut v: Vec<f64> = (0..REPEATS).map(|_| f()).collect();
    median(&mut v)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

/// Seconds to read (and optionally BLAKE3-hash) every file with `threads` threads, each taking
/// every `threads`-th file.
fn read_all(paths: &[PathBuf], threads: usize, hash: bool) -> f64 {
    let started = Instant::now();
    std::thread::scope(|s| {
        for t in 0..threads {
            s.spawn(move || {
                let mut buf = vec![0u8; HASH_BUF];
                for p in paths.iter().skip(t).step_by(threads) {
                    read_one(p, &mut buf, hash);
                }
            });
        }
    });
    started.elapsed().as_secs_f64()
}

fn read_one(path: &Path, buf: &mut [u8], hash: bool) {
    let mut f = File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut hasher = blake3::Hasher::new();
    loop {
        let n = f.read(buf).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        if n == 0 {
            break;
        }
        if hash {
            hasher.update(&buf[..n]);
        }
    }
    std::hint::black_box(hasher.finalize());
}

fn b3sum_version() -> Option<String> {
    let out = Command::new("b3sum").arg("--version").output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn b3sum(ws: &Path, data: &Dataset, threads: Option<usize>) -> f64 {
    let mut cmd = Command::new("b3sum");
    cmd.current_dir(ws).stdout(Stdio::null());
    if let Some(n) = threads {
        cmd.arg("--num-threads").arg(n.to_string());
    }
    // Relative paths keep the argument list well under the kernel's limit.
    for p in &data.paths {
        cmd.arg(p.strip_prefix(ws).unwrap_or(p));
    }
    let (out, secs) = timed(&mut cmd);
    assert!(
        out.status.success(),
        "b3sum failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    secs
}

// ---------------------------------------------------------------------------------------------
// Machine load: the timings are only as good as the machine is quiet, and on a shared 2-core
// machine it often is not (another build, the hypervisor). Measured, so the report can say so.

/// Linux's USER_HZ: /proc/stat and /proc/self/stat count in these ticks on every x86 and arm
/// kernel (it is not the kernel's HZ).
const TICKS_PER_S: f64 = 100.0;

struct CpuMeter {
    started: Instant,
    busy: f64,
    steal: f64,
    own: f64,
}

/// CPU time spent during the measurements.
struct Load {
    wall_s: f64,
    cores: usize,
    /// By processes other than this bench and the tools it ran (and waited for).
    others_s: f64,
    /// Taken by the hypervisor from this machine's cores.
    steal_s: f64,
}

impl Load {
    /// Share of the machine's capacity that others used.
    fn others_share(&self) -> f64 {
        self.others_s / (self.wall_s * self.cores as f64)
    }

    /// Others took more than a tenth of the machine: the timings are noisy.
    fn busy(&self) -> bool {
        self.others_share() > 0.1 || self.steal_s > 0.1 * self.wall_s
    }

    fn describe(&self) -> String {
        format!(
            "other processes used {:.1} CPU-s in {:.1} s ({:.0}% of {} cores), hypervisor steal {:.1} s",
            self.others_s,
            self.wall_s,
            100.0 * self.others_share(),
            self.cores,
            self.steal_s
        )
    }
}

impl CpuMeter {
    fn start() -> Self {
        let (busy, steal) = machine_cpu_s().unwrap_or((f64::NAN, f64::NAN));
        CpuMeter {
            started: Instant::now(),
            busy,
            steal,
            own: own_cpu_s().unwrap_or(f64::NAN),
        }
    }

    /// `None` where /proc cannot be read (not Linux).
    fn stop(&self) -> Option<Load> {
        let (busy, steal) = machine_cpu_s()?;
        let own = own_cpu_s()?;
        let load = Load {
            wall_s: self.started.elapsed().as_secs_f64(),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            others_s: ((busy - self.busy) - (own - self.own)).max(0.0),
            steal_s: steal - self.steal,
        };
        (load.others_s.is_finite() && load.steal_s.is_finite()).then_some(load)
    }
}

/// (busy, steal) seconds of all cores since boot, from /proc/stat's `cpu` line.
fn machine_cpu_s() -> Option<(f64, f64)> {
    let text = fs::read_to_string("/proc/stat").ok()?;
    let ticks: Vec<f64> = text
        .lines()
        .next()?
        .split_whitespace()
        .skip(1)
        .map(|t| t.parse().unwrap_or(0.0))
        .collect();
    // user nice system idle iowait irq softirq steal ...
    let busy = [0, 1, 2, 5, 6].iter().map(|&i| ticks.get(i).copied().unwrap_or(0.0));
    Some((
        busy.sum::<f64>() / TICKS_PER_S,
        ticks.get(7).copied().unwrap_or(0.0) / TICKS_PER_S,
    ))
}

/// CPU seconds of this process and of the children it waited for (every tool run here).
fn own_cpu_s() -> Option<f64> {
    let text = fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces, so split after its `)`):
    // state is field 3; utime, stime, cutime, cstime are fields 14 to 17.
    let fields: Vec<&str> = text.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11..15)?.iter().filter_map(|f| f.parse::<f64>().ok()).sum();
    Some(ticks / TICKS_PER_S)
}

// ---------------------------------------------------------------------------------------------
// Report

struct Summary<'a> {
    settings: &'a Settings,
    data: &'a Dataset,
    dvc_version: Option<String>,
    cold: Cold,
    noop: Noop,
    hashing: Vec<Rate>,
    load: Option<Load>,
    notes: Vec<String>,
}

fn secs(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |s| format!("{s:.3}"))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.1}×", a / b),
        _ => "n/a".into(),
    }
}

fn min_max(v: &[f64]) -> Option<(f64, f64)> {
    let min = v.iter().copied().reduce(f64::min)?;
    Some((min, v.iter().copied().fold(min, f64::max)))
}

impl Summary<'_> {
    fn gib(&self) -> f64 {
        self.data.total_bytes as f64 / GIB
    }

    fn cold_dvc(&self) -> Option<f64> {
        self.cold.dvc.as_ref()?.as_ref().ok().map(|r| r.wall_s)
    }

    fn warmup_dvc(&self) -> Option<f64> {
        self.noop.warmup_dvc.as_ref()?.as_ref().ok().map(|r| r.wall_s)
    }

    fn noop_lfd(&self) -> Vec<f64> {
        self.noop.lfd.iter().map(|r| r.wall_s).collect()
    }

    fn noop_dvc(&self) -> Vec<f64> {
        self.noop.dvc.iter().map(|r| r.wall_s).collect()
    }

    fn print(&self) {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let (lfd_noop, dvc_noop) = (self.noop_lfd(), self.noop_dvc());
        let med = |v: &[f64]| (!v.is_empty()).then(|| median(&mut v.to_vec()));
        let (lm, dm) = (med(&lfd_noop), med(&dvc_noop));
        let range = |v: &[f64]| min_max(v).map_or("n/a".into(), |(a, b)| format!("{a:.3}–{b:.3}"));
        let reported: Vec<f64> = self.noop.lfd.iter().map(|r| r.reported_s).collect();
        let hashed: Vec<String> = self.noop.lfd.iter().map(|r| r.files_hashed.to_string()).collect();
        println!();
        println!(
            "## lfdpipe vs DVC: {} files, {:.2} GiB in {PARTS} directories, {} stages",
            self.data.paths.len(),
            self.gib(),
            PARTS + 1
        );
        println!();
        println!(
            "{cores} cores; lfdpipe with its default --jobs ({cores}); DVC {} with its default \
             hashing threads (half the cores, 1 to 4: {}). All files are in the page cache \
             (caches cannot be dropped here): these are CPU and syscall costs, not disk costs. \
             Times are wall-clock, process start to exit.",
            self.dvc_version.as_deref().unwrap_or("not available"),
            (cores / 2).clamp(1, 4),
        );
        if let Some(l) = &self.load {
            println!();
            println!(
                "Machine load during the measurements: {}.{}",
                l.describe(),
                if l.busy() {
                    " **Not quiet: rerun for steadier numbers.**"
                } else {
                    ""
                }
            );
        }
        println!();
        println!("| run | lfdpipe (s) | DVC (s) | DVC / lfdpipe |");
        println!("|---|---:|---:|---:|");
        println!(
            "| cold first run (hash everything, run {} stages) | {} | {} | {} |",
            PARTS + 1,
            secs(Some(self.cold.lfd.wall_s)),
            secs(self.cold_dvc()),
            ratio(self.cold_dvc(), Some(self.cold.lfd.wall_s))
        );
        println!(
            "| warm-up no-op run (after the {:.1} s wait; lfdpipe rehashes what it could not trust yet) | {} | {} | |",
            RACY_WAIT.as_secs_f64(),
            secs(Some(self.noop.warmup_lfd.wall_s)),
            secs(self.warmup_dvc()),
        );
        println!(
            "| **no-op run, median of {NOOP_RUNS}** | **{}** | **{}** | **{}** |",
            secs(lm),
            secs(dm),
            ratio(dm, lm)
        );
        println!("| no-op run, min–max | {} | {} | |", range(&lfd_noop), range(&dvc_noop));
        println!(
            "| no-op run, time lfdpipe reports itself (median) | {} | | |",
            secs(med(&reported))
        );
        println!(
            "| files hashed in the no-op runs (warm-up: {}) | {} | | |",
            self.noop.warmup_lfd.files_hashed,
            hashed.join(", ")
        );
        println!();
        let read1 = self.hashing.first().map(|r| r.seconds);
        println!(
            "| cold hashing of {:.2} GiB (median of {REPEATS}) | s | GiB/s | time vs plain read, 1 thread |",
            self.gib()
        );
        println!("|---|---:|---:|---:|");
        for r in &self.hashing {
            println!(
                "| {} | {:.3} | {:.2} | {} |",
                r.what,
                r.seconds,
                self.gib() / r.seconds,
                ratio(Some(r.seconds), read1)
            );
        }
        println!();
        if self.notes.is_empty() {
            println!("Checks: every lfdpipe no-op stage was `cached` with 0 files hashed; DVC reported nothing changed; both pipelines counted the same files.");
        } else {
            println!("Notes (unexpected behaviour):");
            for n in &self.notes {
                println!("- {n}");
            }
        }
    }

    fn to_json(&self) -> Value {
        let (lfd_noop, dvc_noop) = (self.noop_lfd(), self.noop_dvc());
        let med = |v: &[f64]| (!v.is_empty()).then(|| median(&mut v.to_vec()));
        json!({
            "files": self.data.paths.len(),
            "total_bytes": self.data.total_bytes,
            "parts": PARTS,
            "stages": PARTS + 1,
            "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
            "page_cache": "warm (caches cannot be dropped)",
            "workspace": self.settings.base.join("ws"),
            "dvc_version": self.dvc_version,
            "cold_first_run_s": { "lfdpipe": self.cold.lfd.wall_s, "dvc": self.cold_dvc() },
            "noop_warmup_s": { "lfdpipe": self.noop.warmup_lfd.wall_s, "dvc": self.warmup_dvc() },
            "noop_runs_s": { "lfdpipe": lfd_noop, "dvc": dvc_noop },
            "noop_median_s": { "lfdpipe": med(&lfd_noop), "dvc": med(&dvc_noop) },
            "noop_ratio_dvc_over_lfdpipe": match (med(&dvc_noop), med(&lfd_noop)) {
                (Some(d), Some(l)) if l > 0.0 => Some(d / l),
                _ => None,
            },
            "noop_lfdpipe_reported_s": self.noop.lfd.iter().map(|r| r.reported_s).collect::<Vec<_>>(),
            "noop_lfdpipe_files_hashed": self.noop.lfd.iter().map(|r| r.files_hashed).collect::<Vec<_>>(),
            "hashing": self.hashing.iter().map(|r| json!({
                "what": r.what,
                "seconds": r.seconds,
                "gib_per_s": self.gib() / r.seconds,
            })).collect::<Vec<_>>(),
            "load": self.load.as_ref().map(|l| json!({
                "wall_s": l.wall_s,
                "cores": l.cores,
                "other_processes_cpu_s": l.others_s,
                "steal_s": l.steal_s,
            })),
            "notes": self.notes,
        })
    }

    /// Beside the binary's profile directory: `<target dir>/bench-noop-vs-dvc.json`.
    fn write_json(&self) {
        let target = Path::new(LFDPIPE)
            .parent()
            .and_then(Path::parent)
            .unwrap_or(Path::new("target"));
        let path = target.join("bench-noop-vs-dvc.json");
        let text = serde_json::to_string_pretty(&self.to_json()).expect("JSON always serialises");
        match fs::write(&path, text + "\n") {
            Ok(()) => println!("\nwrote {}", path.display()),
            Err(e) => println!("\ncannot write {}: {e}", path.display()),
        }
    }
}
