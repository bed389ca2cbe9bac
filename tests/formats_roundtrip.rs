//! Encoder → decoder round trips through every format.

use rotorcast::events::{read_all, Event, EventBatch, Geometry, Trigger};
use rotorcast::formats::{self, evt3::Evt3Writer, Format, OpenOptions};
use std::path::Path;

const ALL: [Format; 5] = [Format::Evt3, Format::Evt2, Format::Evt21, Format::Evt21Legacy, Format::Dat];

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
            if (x + step as u16) % 3 != 0 {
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
    let triggers = vec![Trigger { t: 5_000, id: 3, value: 1 }, Trigger { t: 20_000_000, id: 0, value: 0 }];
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
