//! Every real fixture decodes to the counts, ranges, first/last events and sums in
//! `fixtures/README.md` (times without the time shift unless stated).

mod common;

use rotorcast::events::{Event, EventBatch, DEFAULT_BATCH};
use rotorcast::formats::{self, OpenOptions};
use std::path::Path;

#[derive(Debug, PartialEq, Eq)]
struct Facts {
    events: u64,
    on: u64,
    off: u64,
    t_first: i64,
    t_last: i64,
    t_min: i64,
    t_max: i64,
    first: Event,
    last: Event,
    sum_x: u64,
    sum_y: u64,
}

fn facts(path: &Path, opts: &OpenOptions) -> Facts {
    let mut src = formats::open(path, opts).unwrap();
    let mut b = EventBatch::default();
    let mut f = Facts {
        events: 0,
        on: 0,
        off: 0,
        t_first: 0,
        t_last: 0,
        t_min: i64::MAX,
        t_max: i64::MIN,
        first: Event { t: 0, x: 0, y: 0, p: 0 },
        last: Event { t: 0, x: 0, y: 0, p: 0 },
        sum_x: 0,
        sum_y: 0,
    };
    while src.next_batch(&mut b, DEFAULT_BATCH).unwrap() {
        if f.events == 0 {
            f.first = b.get(0);
        }
        f.last = b.get(b.len() - 1);
        f.events += b.len() as u64;
        for e in b.iter() {
            if e.p == 1 {
                f.on += 1
            } else {
                f.off += 1
            }
            f.t_min = f.t_min.min(e.t);
            f.t_max = f.t_max.max(e.t);
            f.sum_x += e.x as u64;
            f.sum_y += e.y as u64;
        }
    }
    f.t_first = f.first.t;
    f.t_last = f.last.t;
    f
}

fn raw() -> OpenOptions {
    OpenOptions { time_shift: false, ..Default::default() }
}

#[test]
fn evk4_evt3_matches_readme_facts() {
    let Some(p) = common::shared_fixture("events/evk4_evt3.raw") else { return };
    let f = facts(&p, &raw());
    assert_eq!((f.events, f.on, f.off), (1_218_618, 553_295, 665_323));
    assert_eq!((f.t_first, f.t_last), (11_200_224, 21_968_221));
    assert_eq!(f.first, Event { t: 11_200_224, x: 484, y: 315, p: 1 });
    assert_eq!(f.last, Event { t: 21_968_221, x: 471, y: 350, p: 0 });
    assert_eq!((f.sum_x, f.sum_y), (606_868_036, 367_486_055));
}

#[test]
fn gen41_street_evt3_vendored_matches_readme_facts() {
    let p = common::vendored("gen41_street_evt3.raw");
    let f = facts(&p, &raw());
    eprintln!("{f:?}");
    assert_eq!((f.events, f.on, f.off), (219_596, 115_532, 104_064));
}
