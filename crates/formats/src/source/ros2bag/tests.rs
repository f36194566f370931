//! Bags written by our own writer, then compressed, split, cut and emptied as rosbag2 and its
//! failures leave them: each must read as the plain bag reads, or fail naming the file.

use super::*;
use crate::record::{create, Format, Value};
use std::path::Path;

/// (channel topic, log time, payload) of every message, and the report.
type Read = (Vec<(String, i64, Vec<u8>)>, ReadReport);

fn read_all(path: &Path, recover: bool) -> Result<Read, ReadError> {
    let mut topics = std::collections::HashMap::new();
    let mut got = Vec::new();
    let report = read(path, ReadOptions { recover }, &mut |ev: Event<'_>| {
        match ev {
            Event::Channel(c) => {
                topics.insert(c.id, c.topic.clone());
            }
            Event::Message(m) => got.push((topics[&m.channel].clone(), m.log_time, m.data.to_vec())),
        }
        Ok(())
    })?;
    Ok((got, report))
}

/// A one-file bag `dir/stem` of `n` strings on /chatter, from time `t0` on; returns its storage file.
fn write_bag(dir: &Path, stem: &str, format: Format, t0: i64, n: usize) -> PathBuf {
    let mut w = create(format, dir, stem).unwrap();
    let t = w.add_topic("/chatter", "std_msgs/String").unwrap();
    for k in 0..n {
        let text = format!("{stem} {k}");
        w.write(t, t0 + k as i64, &Value::Msg(vec![Value::Str(text)])).unwrap();
    }
    w.finish().unwrap();
    let ext = if format == Format::Ros2Mcap { "mcap" } else { "db3" };
    dir.join(stem).join(format!("{stem}_0.{ext}"))
}

fn metadata(dir: &Path, files: &[&str], compression: &str) {
    let list: String = files.iter().map(|f| format!("    - {f}\n")).collect();
    let yaml = format!(
        "rosbag2_bagfile_information:\n  version: 4\n  storage_identifier: sqlite3\n  {compression}\n  \
         relative_file_paths:\n{list}"
    );
    std::fs::write(dir.join("metadata.yaml"), yaml).unwrap();
}

fn zstd_file(from: &Path, to: &Path) {
    let bytes = std::fs::read(from).unwrap();
    std::fs::write(to, zstd::encode_all(&bytes[..], 3).unwrap()).unwrap();
}

#[test]
fn file_compressed_storage_reads_as_the_plain_storage() {
    for format in [Format::Ros2Db3, Format::Ros2Mcap] {
        let tmp = tempfile::tempdir().unwrap();
        let file = write_bag(tmp.path(), "plain", format, 1_000, 40);
        let plain = read_all(&tmp.path().join("plain"), false).unwrap();
        let bag = tmp.path().join("zipped");
        std::fs::create_dir(&bag).unwrap();
        let name = format!("zipped_0.{}.zstd", file.extension().unwrap().to_string_lossy());
        zstd_file(&file, &bag.join(&name));
        // rosbag2 before Foxy listed the files under the folder's name.
        metadata(
            &bag,
            &[&format!("zipped/{name}")],
            "compression_format: zstd\n  compression_mode: FILE",
        );
        let zipped = read_all(&bag, false).unwrap();
        assert_eq!(zipped.0, plain.0, "{format:?}");
        assert_eq!(zipped.1.messages, 40);
        // Cut short: an error naming the compressed file; under recover what decompresses.
        let bytes = std::fs::read(bag.join(&name)).unwrap();
        std::fs::write(bag.join(&name), &bytes[..bytes.len() / 2]).unwrap();
        let e = read_all(&bag, false).unwrap_err().to_string();
        assert!(e.contains(&name) && e.contains("zstd"), "{e}");
        let (kept, report) = read_all(&bag, true).unwrap();
        assert!(kept.len() < 40, "{format:?}");
        assert!(
            report.skipped.iter().all(|s| !s.contains("lfdpipe-")),
            "{:?}",
            report.skipped
        );
        assert!(report.skipped.iter().any(|s| s.contains(&name)), "{:?}", report.skipped);
    }
}

#[test]
fn message_compressed_payloads_are_decompressed_or_named() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write_bag(tmp.path(), "m", Format::Ros2Db3, 5, 10);
    let plain = read_all(&tmp.path().join("m"), false).unwrap();
    {
        let conn = rusqlite::Connection::open(&file).unwrap();
        let rows: Vec<(i64, Vec<u8>)> = conn
            .prepare("SELECT id, data FROM messages")
            .unwrap()
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        for (id, data) in rows {
            let z = if id == 4 {
                b"not zstd".to_vec()
            } else {
                zstd::encode_all(&data[..], 1).unwrap()
            };
            conn.execute("UPDATE messages SET data = ?1 WHERE id = ?2", rusqlite::params![z, id])
                .unwrap();
        }
    }
    let bag = tmp.path().join("m");
    metadata(
        &bag,
        &["m_0.db3"],
        "compression_format: zstd\n  compression_mode: MESSAGE",
    );
    let e = read_all(&bag, false).unwrap_err().to_string();
    assert!(e.contains("m_0.db3") && e.contains("compression_mode MESSAGE"), "{e}");
    let (got, report) = read_all(&bag, true).unwrap();
    let want: Vec<_> = plain
        .0
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != 3)
        .map(|(_, m)| m.clone())
        .collect();
    assert_eq!(got, want);
    assert_eq!((report.messages, report.lost_messages), (9, 1));
    assert!(
        report.skipped[0].contains("1 message(s) skipped"),
        "{:?}",
        report.skipped
    );
}

/// A bag of three storage files, 10 messages each; returns the folder.
fn split_bag(tmp: &Path) -> PathBuf {
    let bag = tmp.join("split");
    std::fs::create_dir(&bag).unwrap();
    let mut names = Vec::new();
    for k in 0..3 {
        let file = write_bag(tmp, &format!("part{k}"), Format::Ros2Db3, 100 * k, 10);
        let name = format!("split_{k}.db3");
        std::fs::copy(file, bag.join(&name)).unwrap();
        names.push(name);
    }
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    metadata(&bag, &names, "compression_mode: \"\"");
    bag
}

#[test]
fn a_damaged_file_of_a_split_bag_is_skipped_under_recover_and_named_otherwise() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = split_bag(tmp.path());
    assert_eq!(read_all(&bag, false).unwrap().0.len(), 30);
    let middle = bag.join("split_1.db3");
    let whole = std::fs::read(&middle).unwrap();
    for (what, bytes) in [("empty", &whole[..0]), ("cut short", &whole[..whole.len() / 2])] {
        std::fs::write(&middle, bytes).unwrap();
        let e = read_all(&bag, false).unwrap_err().to_string();
        assert!(
            e.contains("split_1.db3") && e.contains(what) && e.contains("--recover"),
            "{e}"
        );
        let (got, report) = read_all(&bag, true).unwrap();
        let from = |p: &str| {
            got.iter()
                .filter(|m| m.2.windows(p.len()).any(|w| w == p.as_bytes()))
                .count()
        };
        assert_eq!((from("part0"), from("part2")), (10, 10), "{what}");
        assert_eq!(report.messages, got.len() as u64);
        assert!(
            report
                .skipped
                .iter()
                .any(|s| s.contains("split_1.db3") && s.contains(what)),
            "{what}: {:?}",
            report.skipped
        );
    }
}

#[test]
fn a_storage_file_alone_reads_as_its_bag() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write_bag(tmp.path(), "alone", Format::Ros2Db3, 7, 5);
    let bag = read_all(&tmp.path().join("alone"), false).unwrap();
    let alone = read_all(&file, false).unwrap();
    assert_eq!(alone.0, bag.0);
    assert_eq!(storage_files(&file).unwrap(), vec![file.clone()]);
}

#[test]
fn a_storage_file_that_is_neither_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("odd");
    std::fs::create_dir(&bag).unwrap();
    std::fs::write(bag.join("odd_0.db3"), b"just some text, no database").unwrap();
    metadata(&bag, &["odd_0.db3"], "compression_mode: \"\"");
    let e = read_all(&bag, false).unwrap_err().to_string();
    assert!(e.contains("odd_0.db3") && e.contains("SQLite"), "{e}");
}
