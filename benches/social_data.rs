//! The DBSoC data at the thesis' sizes: `lfdpipe synth` of social-group (90 episodes, 27 000
//! samples) and social-follow (100 episodes, 43 500), `lfdpipe ingest --map` of each (the
//! release binary, as a user runs it), then reading the frames with `data::social`,
//! rendering every frame's ternary image (default spec: 60 × 60) and building every frame's
//! GBR vector (K = 4, T = 5: 120 numbers).
//!
//! Peer: `benches/peers/social_image_numpy.py` renders the same images with numpy by the rules
//! documented in `algo::social::image` (what a user would otherwise write) on the same frames,
//! and checks its first 2000 images against ours pixel by pixel. Ratio printed: numpy seconds /
//! lfdpipe seconds (rendering only, loading not timed on either side).
//!
//! Run: `cargo bench --bench social_data`. `LFDPIPE_BENCH_SKIP_PEER=1`: lfdpipe alone;
//! `LFDPIPE_BENCH_DIR`: keep the data there (default a temp dir, removed).
//!
//! Measured 2026-12-14 04:23 on the 2-core development VM (load average ~6 from other builds),
//! one run, release:
//!
//! | task   | frames | synth  | ingest | load   | render (60 × 60) | GBR vectors | numpy render | numpy / lfdpipe | images equal |
//! |--------|--------|--------|--------|--------|------------------|-------------|--------------|-----------------|--------------|
//! | group  | 27 000 | 0.27 s | 0.11 s | 0.01 s | 0.085 s          | 0.004 s     | 4.92 s       | 58×             | 2000 of 2000 |
//! | follow | 43 500 | 0.85 s | 0.25 s | 0.05 s | 0.216 s          | 0.010 s     | 8.12 s       | 38×             | 2000 of 2000 |

// A benchmark is a script: a failed step panics with its message, and main reads top to bottom.
#![allow(clippy::unwrap_used, clippy::too_many_lines)]

use lfdpipe::data::social as social_data;
use lfdpipe_algo::social::{stacked, GBR_PEOPLE, GBR_STEPS};
use lfdpipe_algo::social::{ImageSpec, Renderer};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const HEAD: usize = 2000;

fn run(args: &[&str]) -> f64 {
    let t = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_lfdpipe"))
        .args(args)
        .output()
        .expect("run lfdpipe");
    assert!(
        out.status.success(),
        "lfdpipe {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    t.elapsed().as_secs_f64()
}

fn main() {
    let keep = std::env::var("LFDPIPE_BENCH_DIR").ok().map(PathBuf::from);
    let tmp = tempfile::tempdir().expect("temp dir");
    let root = keep.clone().unwrap_or_else(|| tmp.path().to_path_buf());
    let renderer = Renderer::new(ImageSpec::default()).expect("default spec");
    for (world, episodes) in [("social-group", 90), ("social-follow", 100)] {
        let rec = root.join(world).join("recordings");
        let data = root.join(world).join("dataset");
        let _ = std::fs::remove_dir_all(root.join(world));
        let s = run(&[
            "synth",
            world,
            "--episodes",
            &episodes.to_string(),
            "--seed",
            "1",
            "--out",
            rec.to_str().unwrap(),
        ]);
        let mut args = vec!["ingest".to_string()];
        let mut files: Vec<PathBuf> = std::fs::read_dir(&rec)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        files.sort();
        args.extend(files.iter().map(|p| p.display().to_string()));
        args.extend(
            [
                "--map",
                rec.join("map.toml").to_str().unwrap(),
                "--out",
                data.to_str().unwrap(),
            ]
            .map(String::from),
        );
        let i = run(&args.iter().map(String::as_str).collect::<Vec<_>>());

        let t = Instant::now();
        let eps = social_data::load(&data).expect("load");
        let load = t.elapsed().as_secs_f64();
        let frames: usize = eps.iter().map(|e| e.len()).sum();

        let t = Instant::now();
        let mut image = vec![0.0f32; renderer.len()];
        let mut lit = 0usize;
        let mut head: Vec<f32> = Vec::with_capacity(HEAD * renderer.len());
        for e in &eps {
            for step in &e.people {
                renderer.render_into(step, &mut image);
                lit += image.iter().filter(|&&v| v > 0.0).count();
                if head.len() < HEAD * renderer.len() {
                    head.extend_from_slice(&image);
                }
            }
        }
        let render = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let mut numbers = 0;
        for e in &eps {
            numbers += stacked(&e.people, GBR_PEOPLE, GBR_STEPS).unwrap().len();
        }
        let vectors = t.elapsed().as_secs_f64();
        println!(
            "{world}: {episodes} episodes, {frames} frames; synth {s:.2} s, ingest {i:.2} s, load {load:.2} s; \
             render {render:.3} s ({:.0} images/s, {:.1} lit pixels per image); GBR vectors {vectors:.3} s ({numbers} numbers)",
            frames as f64 / render,
            lit as f64 / frames as f64
        );
        if std::env::var("LFDPIPE_BENCH_SKIP_PEER").is_ok() {
            continue;
        }
        let head_path = root.join(world).join("images_head.f32");
        let mut f = std::fs::File::create(&head_path).unwrap();
        for v in &head {
            f.write_all(&v.to_le_bytes()).unwrap();
        }
        peer(&data, &head_path, render);
    }
    drop(tmp);
}

fn peer(data: &Path, head: &Path, ours: f64) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers/social_image_numpy.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(data.join("frames.parquet"))
        .arg(head)
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            print!("  numpy peer: {text}");
            if let Some(secs) = text
                .split("render ")
                .nth(1)
                .and_then(|s| s.split(' ').next())
                .and_then(|s| s.parse::<f64>().ok())
            {
                println!("  ratio numpy / lfdpipe (render): {:.1}", secs / ours);
            }
        }
        Ok(o) => println!("  numpy peer failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => println!("  numpy peer not run: {e}"),
    }
}
