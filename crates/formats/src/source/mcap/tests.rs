//! The MCAP reader on files that the `mcap` crate writes: whole, and cut inside a chunk.

use super::*;
use std::io::Cursor;

/// A message, owned: (channel, sequence, log time, publish time, data).
type Msg = (u32, Option<u32>, i64, i64, Vec<u8>);

fn collect(bytes: &[u8], recover: bool) -> (Result<ReadReport, ReadError>, Vec<Msg>) {
    let mut got = Vec::new();
    let result = read_bytes(bytes, Path::new("t.mcap"), ReadOptions { recover }, &mut |ev: Event<
        '_,
    >| {
        if let Event::Message(m) = ev {
            got.push((m.channel, m.sequence, m.log_time, m.publish_time, m.data.to_vec()));
        }
        Ok(())
    });
    (result, got)
}

/// `n` messages on two channels, of 80 to 200 bytes that compress about 2:1, all in one chunk
/// (as a recorder that never reaches its chunk size writes them); the sequence numbers are the
/// writer's own, per channel, starting at 7.
fn single_chunk_file(compression: Option<::mcap::Compression>, n: u32) -> Vec<u8> {
    let mut w = ::mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(None)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w.add_schema("pkg/msg/Blob", "ros2msg", b"uint8[] data").unwrap();
    let channels = [
        w.add_channel(schema, "/a", "cdr", &Default::default()).unwrap(),
        w.add_channel(schema, "/b", "cdr", &Default::default()).unwrap(),
    ];
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for i in 0..n {
        let channel_id = channels[(i % 2) as usize];
        let len = 80 + (i as usize * 37) % 121;
        let data: Vec<u8> = (0..len)
            .map(|k| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Every other byte random: compressible, but not to nothing.
                if k % 2 == 0 {
                    state as u8
                } else {
                    (k / 2) as u8
                }
            })
            .collect();
        let header = ::mcap::records::MessageHeader {
            channel_id,
            sequence: 7 + i / 2,
            log_time: 1_000_000_000 + u64::from(i) * 1_000,
            publish_time: 999_000_000 + u64::from(i) * 1_000,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// The top-level records: (offset, opcode, length of the body).
fn top_level(bytes: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut pos = MAGIC.len();
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push((pos, bytes[pos], len));
        pos += 9 + len;
    }
    out
}

fn the_chunk(bytes: &[u8]) -> (usize, usize) {
    let chunks: Vec<(usize, usize)> = top_level(bytes)
        .into_iter()
        .filter(|r| r.1 == op::CHUNK)
        .map(|(at, _, len)| (at, len))
        .collect();
    assert_eq!(chunks.len(), 1, "one chunk");
    chunks[0]
}

#[test]
fn messages_carry_their_sequence_numbers() {
    let bytes = single_chunk_file(Some(::mcap::Compression::Zstd), 10);
    let (result, got) = collect(&bytes, false);
    assert_eq!(result.unwrap().messages, 10);
    let seqs: Vec<Option<u32>> = got.iter().map(|m| m.1).collect();
    let want: Vec<Option<u32>> = (0..10).map(|i| Some(7 + i / 2)).collect();
    assert_eq!(seqs, want);
    assert_eq!((got[3].2, got[3].3), (1_000_003_000, 999_003_000));
}

/// A file whose one chunk is cut keeps every message of the chunk that the cut leaves whole,
/// in order, and nothing else; the strict reader's error counts exactly those.
#[test]
fn a_cut_inside_a_chunk_keeps_every_whole_record_before_it() {
    let kinds = [Some(::mcap::Compression::Zstd), Some(::mcap::Compression::Lz4), None];
    for compression in kinds {
        let bytes = single_chunk_file(compression, 3000);
        let (result, full) = collect(&bytes, false);
        assert_eq!(result.unwrap().messages, 3000);
        let (at, len) = the_chunk(&bytes);
        assert!(len > 250_000, "{compression:?}: a chunk of {len} bytes");
        let mut last = 0;
        for k in 1..=40 {
            let cut = at + 9 + len * k / 41;
            let ctx = format!("{compression:?}, cut at {cut} of {}", bytes.len());
            let (result, kept) = collect(&bytes[..cut], true);
            let report = result.unwrap_or_else(|e| panic!("{ctx}: {e}"));
            assert_eq!(kept[..], full[..kept.len()], "{ctx}: a prefix of the whole file's");
            assert_eq!(report.messages, kept.len() as u64, "{ctx}");
            assert!(
                kept.len() >= last,
                "{ctx}: {} kept, {last} from a shorter cut",
                kept.len()
            );
            last = kept.len();
            let note = format!("kept the {} complete message(s) before the cut", kept.len());
            assert!(
                report.skipped.iter().any(|s| s.contains(&note)),
                "{ctx}: {:?}",
                report.skipped
            );
            // Past the first compressed block there is always something to keep: the 362 KB
            // file cut at 300 KB kept nothing.
            if k >= 30 {
                assert!(kept.len() > 1000, "{ctx}: kept {}", kept.len());
            }
            match collect(&bytes[..cut], false) {
                (Err(ReadError::Truncated { complete, offset, .. }), sent) => {
                    assert_eq!(
                        complete,
                        kept.len() as u64,
                        "{ctx}: the error counts what recover keeps"
                    );
                    assert_eq!(offset, at as u64, "{ctx}");
                    assert!(sent.is_empty(), "{ctx}: strict sends nothing of a cut chunk");
                }
                other => panic!("{ctx}: {:?}", other.0),
            }
        }
        // Cut in the chunk's own fields: nothing of it, and no error under recover.
        let (result, kept) = collect(&bytes[..at + 9 + 20], true);
        assert!(result.is_ok() && kept.is_empty());
    }
}

/// Padding after a chunk's records (a later format's fields) cut short leaves the records
/// whole: the chunk is read and checked as any other.
#[test]
fn a_cut_after_a_chunks_records_keeps_the_whole_chunk() {
    let bytes = single_chunk_file(Some(::mcap::Compression::Zstd), 200);
    let (at, len) = the_chunk(&bytes);
    let mut padded = bytes[..at + 9 + len].to_vec();
    padded.extend([0u8; 16]);
    let new_len = (len + 16) as u64;
    padded[at + 1..at + 9].copy_from_slice(&new_len.to_le_bytes());
    let cut = &padded[..padded.len() - 5];
    let (result, kept) = collect(cut, true);
    result.unwrap();
    assert_eq!(kept.len(), 200);
    // A flipped byte in the records is still caught by the chunk's CRC.
    let mut bad = cut.to_vec();
    bad[at + 9 + len - 100] ^= 0x10;
    let (result, kept) = collect(&bad, true);
    assert!(kept.is_empty(), "kept {}", kept.len());
    assert!(result.unwrap().skipped.iter().any(|s| s.contains("opcode 0x06")));
}
