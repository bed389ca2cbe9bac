//! The ECF chunk codec against the reference vectors (Prophesee's encoder output) and by
//! round-trip property tests of our encoder through our decoder.

use crate::common;
use crate::hdf5_support;

use hdf5_support::{assert_same_events, read_truth, VECTORS};
use proptest::prelude::*;
use rotorcast::events::{Event, EventBatch};
use rotorcast::formats::hdf5::ecf::{self, Coords, EventSlice};

fn vector(name: &str, ext: &str) -> std::path::PathBuf {
    common::vendored(&format!("hdf5/ecf_vectors/{name}.{ext}"))
}

fn manifest() -> serde_json::Value {
    let text = std::fs::read_to_string(common::vendored("hdf5/ecf_vectors/manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn slice(b: &EventBatch) -> EventSlice<'_> {
    EventSlice::of(b, 0..b.len())
}

#[test]
fn every_reference_vector_decodes_to_its_expected_events_with_its_encoding() {
    let m = manifest();
    for name in VECTORS {
        let stream = std::fs::read(vector(name, "ecf")).unwrap();
        let want = read_truth(&vector(name, "events.bin"));
        assert_eq!(want.len() as u64, m[name]["n"].as_u64().unwrap(), "{name}");
        assert_eq!(stream.len() as u64, m[name]["ecf_bytes"].as_u64().unwrap());
        let h = ecf::header(&stream).unwrap();
        assert_eq!(h.coords.name(), m[name]["variant"].as_str().unwrap(), "{name}");
        let mut got = EventBatch::default();
        assert_eq!(ecf::decode(&stream, &mut got).unwrap(), want.len(), "{name}");
        assert_same_events(&got, &want, name);
    }
}

#[test]
fn our_encoder_picks_the_reference_encoding_and_reproduces_its_bytes() {
    // The reference encoder can leave stale scratch values in padding: v11's last x word has a
    // mask bit for an event past n. There our bytes differ and only the decoded events agree.
    let stale = ["v11_stale_mask_bits"];
    let mut differing = vec![];
    for name in VECTORS {
        let stream = std::fs::read(vector(name, "ecf")).unwrap();
        let events = read_truth(&vector(name, "events.bin"));
        // v09's stream was encoded from unsorted input: re-encode that input.
        let input = if name == "v09_unsorted_ts_lossy" {
            read_truth(&vector(name, "input.bin"))
        } else {
            events.clone()
        };
        let mut ours = vec![];
        let coords = ecf::encode(&slice(&input), None, &mut ours).unwrap();
        assert_eq!(coords, ecf::header(&stream).unwrap().coords, "{name}: encoding choice");
        let mut back = EventBatch::default();
        ecf::decode(&ours, &mut back).unwrap();
        assert_same_events(&back, &events, name);
        if ours != stream {
            assert_eq!(ours.len(), stream.len(), "{name}: same size even where padding differs");
            differing.push(name);
        }
    }
    assert_eq!(differing, stale, "vectors whose bytes differ from the reference encoder's");
}

#[test]
fn backwards_timestamps_are_clamped_like_the_reference_v09() {
    let input = read_truth(&vector("v09_unsorted_ts_lossy", "input.bin"));
    let expected = read_truth(&vector("v09_unsorted_ts_lossy", "events.bin"));
    assert_ne!(input.t, expected.t, "the vector is lossy");
    let mut s = vec![];
    ecf::encode(&slice(&input), None, &mut s).unwrap();
    assert_eq!(s, std::fs::read(vector("v09_unsorted_ts_lossy", "ecf")).unwrap());
    let mut got = EventBatch::default();
    ecf::decode(&s, &mut got).unwrap();
    assert_same_events(&got, &expected, "v09");
    // The clamp is the running maximum.
    let mut max = i64::MIN;
    let clamped: Vec<i64> = input
        .t
        .iter()
        .map(|&t| {
            max = max.max(t);
            max
        })
        .collect();
    assert_eq!(got.t, clamped);
}

#[test]
fn the_encoder_rejects_what_ecf_cannot_store() {
    let ev = |x, y, p, t| Event { x, y, p, t };
    for bad in [ev(2048, 0, 0, 0), ev(0, 2048, 0, 0), ev(0, 0, 2, 0), ev(0, 0, 0, -1)] {
        let b: EventBatch = [bad].into_iter().collect();
        assert!(ecf::encode(&slice(&b), None, &mut vec![]).is_err(), "{bad:?}");
    }
    let b: EventBatch = (0..65_536).map(|i| ev(0, 0, 0, i)).collect();
    assert!(matches!(
        ecf::encode(&slice(&b), None, &mut vec![]),
        Err(ecf::EncodeError::TooMany(65_536))
    ));
}

/// Random chunks shaped like real data: bursts of equal times, row runs, consecutive x.
fn chunk_strategy(max_n: usize) -> impl Strategy<Value = EventBatch> {
    (
        0u64..(1 << 40),
        prop::collection::vec(
            (
                prop_oneof![Just(0u64), 0u64..15, 15u64..100_000, Just(1u64 << 33)],
                0u16..=2047,
                0u16..=2047,
                0u8..=1,
                prop_oneof![Just(1usize), 1usize..8, 30usize..40, 120usize..300],
                prop::bool::ANY,
            ),
            0..max_n,
        ),
    )
        .prop_map(|(t0, steps)| {
            let mut b = EventBatch::default();
            let mut t = t0 as i64;
            for (dt, x, y, p, len, line) in steps {
                t += dt as i64;
                for k in 0..len {
                    // a "line" burst: same y, consecutive x (with skips); else scattered.
                    let (xx, yy) = if line {
                        ((x as usize + k + k / 3).min(2047) as u16, y)
                    } else {
                        (
                            (x as usize * 7 + k * 131) as u16 % 2048,
                            (y as usize + k * 3) as u16 % 2048,
                        )
                    };
                    b.push(Event {
                        t: t + (k / 5) as i64,
                        x: xx,
                        y: yy,
                        p: p ^ (k % 2) as u8 & line as u8,
                    });
                }
                t += (len / 5) as i64; // keep times non-decreasing (the lossless case)
            }
            let n = b.len().min(ecf::MAX_EVENTS);
            b.truncate(n);
            b
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn each_forced_encoding_round_trips_random_chunks(b in chunk_strategy(400)) {
        for coords in Coords::ALL {
            let mut s = vec![];
            prop_assert_eq!(ecf::encode(&slice(&b), Some(coords), &mut s).unwrap(), coords);
            prop_assert!(s.len() <= ecf::MAX_STREAM_BYTES);
            let mut back = EventBatch::default();
            prop_assert_eq!(ecf::decode(&s, &mut back).unwrap(), b.len());
            prop_assert_eq!(&back, &b, "{:?}", coords);
        }
    }

    #[test]
    fn the_automatic_choice_round_trips_random_chunks(b in chunk_strategy(400)) {
        let mut auto = vec![];
        ecf::encode(&slice(&b), None, &mut auto).unwrap();
        let mut back = EventBatch::default();
        ecf::decode(&auto, &mut back).unwrap();
        prop_assert_eq!(&back, &b);
    }

    #[test]
    fn unsorted_times_decode_as_their_running_maximum(
        ts in prop::collection::vec(0i64..1_000_000, 1..300), x in 0u16..2048,
    ) {
        let b: EventBatch = ts.iter().map(|&t| Event { t, x, y: 3, p: 1 }).collect();
        let mut s = vec![];
        ecf::encode(&slice(&b), None, &mut s).unwrap();
        let mut back = EventBatch::default();
        ecf::decode(&s, &mut back).unwrap();
        let mut max = i64::MIN;
        let want: Vec<i64> = ts.iter().map(|&t| { max = max.max(t); max }).collect();
        prop_assert_eq!(back.t, want);
        prop_assert_eq!(back.x, b.x);
    }
}

#[test]
fn a_full_65535_event_chunk_round_trips_in_every_encoding() {
    let b: EventBatch = (0..ecf::MAX_EVENTS as i64)
        .map(|i| Event {
            t: i / 3,
            x: (i % 2048) as u16,
            y: (i / 700 % 2048) as u16,
            p: (i / 5 % 2) as u8,
        })
        .collect();
    for coords in Coords::ALL {
        let mut s = vec![];
        ecf::encode(&slice(&b), Some(coords), &mut s).unwrap();
        let mut back = EventBatch::default();
        ecf::decode(&s, &mut back).unwrap();
        assert_same_events(&back, &b, coords.name());
    }
}
