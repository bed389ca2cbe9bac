//! Encoder → decoder round trips through every format.

use rotorcast::events::{read_all, Event, EventBatch, Geometry, Trigger};
use rotorcast::formats::{self, evt3::Evt3Writer, Format, OpenOptions};
use std::path::Path;

const ALL: [Format; 5] =
    [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat];

fn no_shift() -> OpenOptions {
    OpenOptions { time_shift: false, ..Default::default() }
}

fn decode(format: Format, bytes: Vec<u8>) -> (EventBatch, Vec<Trigger>) {
    let label = if format == Format::Dat { "mem.dat" } else { "mem.raw" };
    let mut src = formats::open_bytes(Path::new(label), bytes, &no_shift()).unwrap();
    assert_eq!(src.format(), format);
    read_all(&mut *src).unwrap()
}

/// Events with vectors (runs along a row), sensor edges, equal times and a 24-bit wrap.
fn tricky_stream(g: Geometry) -> EventBatch {
    let mut b = EventBatch::default();
    let (w, h) = (g.width as u16, g.height as u16);
    let mut t = 4_000i64;
    for step in 0..2000i64 {
        t += step % 7 * 13;
        // A run of 20 pixels along a row ending at the right edge.
        let y = (step as u16 * 37) % h;
        for x in (w - 20)..w {
            if !(x + step as u16).is_multiple_of(3) {
                b.push(Event { t, x, y, p: (step % 2) as u8 });
            }
        }
        b.push(Event { t, x: 0, y: 0, p: 1 });
        b.push(Event { t, x: w - 1, y: h - 1, p: 0 });
        if step == 1000 {
            t += 17_000_000; // past the EVT3 24-bit time-base wrap
        }
    }
    b
}

#[test]
fn evt3_writer_round_trips_in_memory_with_vectors_wraps_and_triggers() {
    let g = Geometry::GEN41;
    let events = tricky_stream(g);
    let triggers =
        vec![Trigger { t: 5_000, id: 3, value: 1 }, Trigger { t: 20_000_000, id: 0, value: 0 }];
    let mut w = Evt3Writer::new(Vec::new(), g).unwrap();
    rotorcast::events::EventSink::write_triggers(&mut w, &triggers).unwrap();
    w.write(&events).unwrap();
    let bytes = w.finish_into().unwrap();
    // Vectors make the file smaller than one ADDR_X word per event.
    assert!(bytes.len() < events.len() * 2, "{} bytes for {} events", bytes.len(), events.len());
    let (back, trig) = decode(Format::Evt3, bytes);
    assert_eq!(back, events);
    assert_eq!(trig, triggers);
}

#[test]
fn every_format_round_trips_the_tricky_stream() {
    let g = Geometry::GEN41;
    let events = tricky_stream(g);
    for f in ALL {
        let bytes = formats::encode_to_vec(f, g, &events, &[]).unwrap();
        let (back, _) = decode(f, bytes);
        assert_eq!(back.len(), events.len(), "{f}");
        assert_eq!(back, events, "{f}");
    }
}

fn evt3_words(
    words: &[u16],
    g: Geometry,
) -> (EventBatch, Vec<Trigger>, rotorcast::events::DecodeStats) {
    let mut bytes = format!("% format EVT3;height={};width={}\n", g.height, g.width).into_bytes();
    for w in words {
        bytes.extend_from_slice(&w.to_le_bytes());
    }
    let mut src = formats::open_bytes(Path::new("w.raw"), bytes, &no_shift()).unwrap();
    let (ev, tr) = read_all(&mut *src).unwrap();
    (ev, tr, src.stats())
}

/// Hand-written EVT3 words: padding and OTHERS are counted, rows and columns outside the
/// sensor are dropped and counted, vectors clip at the right edge, words before the first
/// TIME_HIGH are skipped, TIME_HIGH resets the low part, triggers come apart.
#[test]
fn evt3_word_level_semantics() {
    let g = Geometry { width: 20, height: 10 };
    let words = [
        0x2005, // ADDR_X before any TIME_HIGH: skipped
        0x8001, // TIME_HIGH 1 → t = 4096
        0x9999, // Lucid padding: unknown
        0x0003, // ADDR_Y 3
        0x2805, // ADDR_X 5, ON
        0x6010, // TIME_LOW 16 → t = 4112
        0x300E, // VECT_BASE_X 14, OFF
        0x4FFF, // VECT_12: x 14..26, only 14..20 inside → 6 events, 6 dropped
        0x000C, // ADDR_Y 12 ≥ height
        0x2001, // dropped
        0xE014, // OTHERS: unknown
        0xF123, // CONTINUED_12: unknown
        0x0002, // ADDR_Y 2
        0x8001, // TIME_HIGH 1 again → t back to 4096 (low part restarts)
        0x3800, // VECT_BASE_X 0, ON
        0x5081, // VECT_8 bits 0 and 7 → x 0 and 7
        0x4001, // VECT_12 at base 8: bit 0 → x 8
        0xA301, // EXT_TRIGGER id 3 value 1
    ];
    let (ev, tr, st) = evt3_words(&words, g);
    let want: Vec<Event> = [(4096, 5, 3, 1)]
        .into_iter()
        .chain((14..20).map(|x| (4112, x, 3, 0)))
        .chain([(4096, 0, 2, 1), (4096, 7, 2, 1), (4096, 8, 2, 1)])
        .map(|(t, x, y, p)| Event { t, x, y, p })
        .collect();
    assert_eq!(ev.iter().collect::<Vec<_>>(), want);
    assert_eq!(tr, vec![Trigger { t: 4096, id: 3, value: 1 }]);
    assert_eq!(st.unknown_words, 3);
    assert_eq!(st.out_of_sensor, 7);
    assert_eq!(st.time_wraps, 0);
}

/// A TIME_HIGH step back of ≥ 2048 is a wrap (+2^24 µs); a TIME_LOW step back never is.
#[test]
fn evt3_wrap_rules() {
    let g = Geometry::GEN41;
    let words = [0x8FFE, 0x0001, 0x6800, 0x2001, 0x6700, 0x2002, 0x8001, 0x2003, 0x8000, 0x2004];
    let (ev, _, st) = evt3_words(&words, g);
    let t: Vec<i64> = ev.t.clone();
    let high = 0xFFEi64 << 12;
    assert_eq!(t, vec![high + 0x800, high + 0x700, (1 << 24) + (1 << 12), 1 << 24]);
    assert_eq!(st.time_wraps, 1, "0xFFE → 0x001 wraps; 0x001 → 0x000 does not");
}

/// Long recordings: DAT's 32-bit times (wrap every 2^32 µs ≈ 71.6 min), EVT2/2.1's 34-bit
/// times (≈ 4.77 h) and EVT3's 24-bit base (16.8 s) all unwrap over ~11 h.
#[test]
fn long_recordings_unwrap_in_every_format() {
    let g = Geometry::GEN3;
    let step = (1i64 << 31) - 1;
    let events: EventBatch =
        (0..20i64).map(|k| Event { t: k * step, x: k as u16, y: 1, p: 1 }).collect();
    let last = 19 * step;
    for (f, wraps) in [
        (Format::Evt3, last >> 24),
        (Format::Evt2, last >> 34),
        (Format::Evt21, last >> 34),
        (Format::Dat, last >> 32),
    ] {
        let bytes = formats::encode_to_vec(f, g, &events, &[]).unwrap();
        let label = if f == Format::Dat { "l.dat" } else { "l.raw" };
        let mut src = formats::open_bytes(Path::new(label), bytes, &no_shift()).unwrap();
        let (back, _) = read_all(&mut *src).unwrap();
        assert_eq!(back, events, "{f}");
        assert_eq!(src.stats().time_wraps as i64, wraps, "{f}");
    }
}

/// Every EVT 3.0 vector the writer emits after an ADDR_X names its base again with a
/// VECT_BASE_X, as cameras do: decoders that take an ADDR_X as the vectors' base (faery) then
/// read the same events as those that keep the two apart (OpenEB, this crate).
#[test]
fn evt3_vectors_after_a_single_event_restate_their_base() {
    let g = Geometry::GEN41;
    let mut b = EventBatch::default();
    // A vector at base 400 (OFF), leaving the base at 408; a single ON event elsewhere; then an
    // OFF event at x 408, which the old base could have reached without a VECT_BASE_X.
    for e in [
        (0, 400, 1, 0),
        (0, 401, 1, 0),
        (0, 500, 2, 1),
        (0, 408, 3, 0),
        (0, 409, 3, 0),
        (5, 20, 4, 1),
        (5, 300, 5, 0),
    ] {
        b.push(Event { t: e.0, x: e.1, y: e.2, p: e.3 });
    }
    let mut tricky = tricky_stream(g);
    let end = tricky.t.last().copied().unwrap_or(0);
    for e in b.iter() {
        tricky.push(Event { t: end + e.t, ..e });
    }
    for batch in [b, tricky] {
        let bytes = formats::encode_to_vec(Format::Evt3, g, &batch, &[]).unwrap();
        let body = &bytes[bytes.windows(6).position(|w| w == b"% end\n").map_or(0, |i| i + 6)..];
        let (mut after_addr_x, mut vectors) = (false, 0);
        for w in body.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])) {
            match w >> 12 {
                0x2 => after_addr_x = true,
                0x3 => after_addr_x = false,
                0x4 | 0x5 => {
                    vectors += 1;
                    assert!(
                        !after_addr_x,
                        "a vector word {w:#06x} follows an ADDR_X with no VECT_BASE_X between"
                    );
                }
                _ => {}
            }
        }
        assert!(vectors > 0);
        assert_eq!(decode(Format::Evt3, bytes).0, batch);
    }
}
