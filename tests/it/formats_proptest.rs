//! Property tests: random event streams (time-base wraps, equal times, small backward steps,
//! pixels at the sensor edges, vector runs, triggers) round-trip exactly through every
//! encoder/decoder pair, and mutated real files never panic the decoders.

use crate::common;

use proptest::prelude::*;
use rotorcast::events::{read_all, Event, EventBatch, Geometry, Trigger};
use rotorcast::formats::{self, Format, OpenOptions};
use std::path::Path;

const ALL: [Format; 5] =
    [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat];

#[derive(Clone, Debug)]
enum Step {
    /// Advance time by dt (0 = equal timestamps), then one event.
    Single { dt: i64, x: u16, y: u16, p: u8 },
    /// A short step back (kept only when it crosses no 2^24 µs boundary).
    Back { dt: i64 },
    /// A run along a row at one time: pixels x0, x0+1, … kept where `keep` has a bit.
    Run { x0: u16, y: u16, p: u8, keep: u64, len: u8 },
}

fn dt() -> impl Strategy<Value = i64> {
    prop_oneof![
        4 => Just(0i64),
        8 => 1i64..20,
        3 => 20i64..5000,
        1 => (1i64 << 24) - 100..(1i64 << 24) + 100,   // EVT3 time-base wrap
        1 => (1i64 << 31) - 1_000..(1i64 << 31) - 1,   // DAT's largest step; EVT2's 2^34 after 8
    ]
}

fn coord(max: u16) -> impl Strategy<Value = u16> {
    prop_oneof![Just(0u16), Just(max - 1), 0..max]
}

fn step(g: Geometry) -> impl Strategy<Value = Step> {
    let (w, h) = (g.width as u16, g.height as u16);
    prop_oneof![
        6 => (dt(), coord(w), coord(h), 0u8..2).prop_map(|(dt, x, y, p)| Step::Single { dt, x, y, p }),
        1 => (1i64..60).prop_map(|dt| Step::Back { dt }),
        3 => (coord(w), coord(h), 0u8..2, any::<u64>(), 1u8..64)
            .prop_map(|(x0, y, p, keep, len)| Step::Run { x0, y, p, keep, len }),
    ]
}

fn geometry() -> impl Strategy<Value = Geometry> {
    prop_oneof![
        Just(Geometry::GEN3),
        Just(Geometry::GEN41),
        Just(Geometry { width: 2048, height: 2048 }), // every address bit in use
        Just(Geometry { width: 1, height: 1 }),
        (1u32..300, 1u32..300).prop_map(|(width, height)| Geometry { width, height }),
    ]
}

fn build(g: Geometry, steps: &[Step], start: i64) -> EventBatch {
    let mut b = EventBatch::default();
    let mut t = start;
    for s in steps {
        match *s {
            Step::Single { dt, x, y, p } => {
                t += dt;
                b.push(Event { t, x, y, p });
            }
            Step::Back { dt } => {
                let nt = t - dt;
                if nt >= 0 && nt >> 24 == t >> 24 {
                    t = nt;
                }
            }
            Step::Run { x0, y, p, keep, len } => {
                for i in 0..len as u32 {
                    let x = x0 as u32 + i;
                    if x < g.width && keep >> (i % 64) & 1 == 1 {
                        b.push(Event { t, x: x as u16, y, p });
                    }
                }
            }
        }
    }
    b
}

fn label(f: Format) -> &'static Path {
    Path::new(if f == Format::Dat { "p.dat" } else { "p.raw" })
}

fn no_shift() -> OpenOptions {
    OpenOptions { time_shift: false, ..Default::default() }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn random_streams_round_trip_through_every_format(
        (g, steps, start) in geometry().prop_flat_map(|g| (Just(g), prop::collection::vec(step(g), 0..200), 0i64..20_000_000))
    ) {
        let events = build(g, &steps, start);
        for f in ALL {
            let bytes = formats::encode_to_vec(f, g, &events, &[]).unwrap();
            let mut src = formats::open_bytes(label(f), bytes, &no_shift()).unwrap();
            prop_assert_eq!(src.geometry(), g);
            let (back, trig) = read_all(&mut *src).unwrap();
            prop_assert!(trig.is_empty());
            prop_assert_eq!(&back, &events, "{}", f);
            prop_assert_eq!(src.stats().out_of_sensor, 0);
            prop_assert_eq!(src.stats().unknown_words, 0);
        }
    }

    #[test]
    fn triggers_round_trip_through_the_evt_formats(
        (g, steps) in geometry().prop_flat_map(|g| (Just(g), prop::collection::vec(step(g), 1..100))),
        picks in prop::collection::vec((any::<prop::sample::Index>(), 0u8..16, 0u8..2), 0..10),
    ) {
        // Monotonic times only: a trigger goes before the first event at or after its time.
        let steps: Vec<Step> = steps.into_iter().filter(|s| !matches!(s, Step::Back { .. })).collect();
        let events = build(g, &steps, 100);
        let mut triggers: Vec<Trigger> = if events.is_empty() { vec![] } else {
            picks.iter().map(|(i, id, value)| Trigger { t: events.t[i.index(events.len())], id: *id, value: *value }).collect()
        };
        triggers.sort_by_key(|t| t.t);
        for f in [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy] {
            let bytes = formats::encode_to_vec(f, g, &events, &triggers).unwrap();
            let mut src = formats::open_bytes(label(f), bytes, &no_shift()).unwrap();
            let (back, trig) = read_all(&mut *src).unwrap();
            prop_assert_eq!(&back, &events, "{}", f);
            prop_assert_eq!(&trig, &triggers, "{}", f);
        }
    }

    /// The default shift is what OpenEB subtracts, in every format.
    #[test]
    fn default_shift_subtracts_the_first_time_high(start in 0i64..16_000_000, n in 1usize..50) {
        let g = Geometry::GEN3;
        let events: EventBatch = (0..n).map(|i| Event { t: start + i as i64 * 3, x: 1, y: 2, p: 1 }).collect();
        for (f, shift) in [
            (Format::Evt3, if start >> 12 == 0 { 0 } else { ((start >> 12) - 1) << 12 }),
            (Format::Evt2, (start >> 6) << 6),
            (Format::Evt21, (start >> 6) << 6),
            (Format::Dat, 0),
        ] {
            let bytes = formats::encode_to_vec(f, g, &events, &[]).unwrap();
            let mut src = formats::open_bytes(label(f), bytes, &OpenOptions::default()).unwrap();
            let (back, _) = read_all(&mut *src).unwrap();
            prop_assert_eq!(back.t[0], start - shift, "{}", f);
        }
    }
}

fn decode_ignoring_errors(label: &Path, bytes: Vec<u8>) -> Option<u64> {
    decode_outcome(label, bytes).map(|(n, _)| n)
}

/// Events decoded and whether the source reported the file cut inside a word or record (damage,
/// not an error); `None` for a typed error.
fn decode_outcome(label: &Path, bytes: Vec<u8>) -> Option<(u64, bool)> {
    let mut src = formats::open_bytes(label, bytes, &OpenOptions::default()).ok()?;
    let mut b = EventBatch::default();
    let mut n = 0u64;
    loop {
        match src.next_batch(&mut b, 65_536) {
            Ok(true) => {
                n += b.len() as u64;
                let _ = src.take_triggers();
            }
            Ok(false) => return Some((n, src.damage().is_some_and(|d| d.truncated.is_some()))),
            Err(e) => {
                // Errors name the file.
                assert!(e.to_string().contains(label.to_str().unwrap()), "{e}");
                return None;
            }
        }
    }
}

/// Real bytes and encoded samples of every format, to mutate.
fn corpus() -> Vec<(Format, Vec<u8>)> {
    let street = std::fs::read(common::vendored("gen41_street_evt3.raw")).unwrap();
    let mut out = vec![(Format::Evt3, street[..60_000].to_vec())];
    let ev = build(
        Geometry::GEN3,
        &(0..300u16)
            .map(|i| {
                if i % 3 == 0 {
                    Step::Run {
                        x0: i % 600,
                        y: i % 480,
                        p: (i % 2) as u8,
                        keep: 0xF0F0_FF0F,
                        len: 40,
                    }
                } else {
                    Step::Single { dt: (i % 7) as i64, x: i * 2, y: i, p: 1 }
                }
            })
            .collect::<Vec<_>>(),
        1 << 23,
    );
    let trig = [Trigger { t: 1 << 23, id: 1, value: 1 }];
    for f in ALL {
        let tr: &[Trigger] = if f == Format::Dat { &[] } else { &trig };
        out.push((f, formats::encode_to_vec(f, Geometry::GEN3, &ev, tr).unwrap()));
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Fuzzing by mutation: byte flips, overwrites, truncations and insertions anywhere
    /// (header included) give Ok or a typed error, never a panic or runaway memory.
    #[test]
    fn mutated_files_never_panic(
        which in 0usize..6,
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..40),
        cut in prop::option::of(any::<prop::sample::Index>()),
        insert in prop::option::of((any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..64))),
        header_hit in prop::option::of((0usize..64, any::<u8>())),
    ) {
        let corpus = corpus();
        let (f, mut bytes) = corpus[which % corpus.len()].clone();
        for (i, v) in &flips {
            let k = i.index(bytes.len());
            bytes[k] ^= v;
        }
        if let Some((k, v)) = header_hit {
            let k = k.min(bytes.len() - 1);
            bytes[k] = v;
        }
        if let Some((i, ins)) = insert {
            let k = i.index(bytes.len());
            bytes.splice(k..k, ins);
        }
        if let Some(c) = cut {
            let k = c.index(bytes.len());
            bytes.truncate(k);
        }
        let _ = decode_ignoring_errors(label(f), bytes);
    }
}

/// The mutation fuzzing above is not vacuous: mutated inputs both decode to the end (with
/// events) and stop at what is broken (a typed error, or a cut word reported as damage), for
/// every format in the corpus.
#[test]
fn mutations_reach_both_decoding_and_errors() {
    let corpus = corpus();
    let mut s = 42u64;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        s >> 33
    };
    for (f, bytes) in &corpus {
        let (mut ok_with_events, mut errors) = (0, 0);
        for _ in 0..200 {
            let mut b = bytes.clone();
            for _ in 0..rnd() % 20 {
                let k = rnd() as usize % b.len();
                b[k] ^= rnd() as u8;
            }
            if rnd() % 2 == 0 {
                let k = rnd() as usize % b.len();
                b.truncate(k);
            }
            match decode_outcome(label(*f), b) {
                Some((n, false)) if n > 0 => ok_with_events += 1,
                Some((_, false)) => {}
                Some((_, true)) | None => errors += 1,
            }
        }
        assert!(
            ok_with_events > 20 && errors > 20,
            "{f}: {ok_with_events} decoded, {errors} errors or cut"
        );
    }
}
