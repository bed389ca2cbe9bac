//! Unit tests of the track buffers, the segment scan and the take.

use super::live_job::LiveJob;
use super::take::*;
use super::track_buffer::*;
use super::*;
use crate::fred::annotations::BBox;
use proptest::prelude::Just;

/// A track buffer holding `t` (all at pixel (1, 1)), and a job over all of them whose box
/// is that pixel and whose span holds every time.
fn buffer_and_job(t: &[i64]) -> (TrackBuf, LiveJob) {
    let mut tb = TrackBuf::new(ChunkPool::default());
    tb.rect = (0, 0, 4, 4);
    let n = t.len();
    tb.keep_inside(t, &vec![1; n], &vec![1; n], &vec![1; n]);
    let bbox = BBox { x1: 1.0, y1: 1.0, x2: 2.0, y2: 2.0 };
    let spec = JobSpec {
        meta: JobMeta { track_id: 0, k: 0, t_k: 1 << 20, blades: 2, bbox },
        x0: 1,
        y0: 1,
        x1: 2,
        y1: 2,
    };
    let job = LiveJob { spec, t_lo: 0, track: 0, start: 0, end: n };
    (tb, job)
}

/// What `scan_segment` must give, event by event.
fn scan_by_definition(
    t: &[i64],
    next_change: i64,
    slack: i64,
    mut max_t: i64,
) -> (usize, i64, u64) {
    let mut late = 0;
    for (j, &ti) in t.iter().enumerate() {
        if ti >= next_change {
            return (j, max_t, late);
        }
        late += (ti < max_t.saturating_sub(slack)) as u64;
        max_t = max_t.max(ti);
    }
    (t.len(), max_t, late)
}

proptest::proptest! {
    #[test]
    fn the_segment_scan_equals_its_definition(
        // Runs in time order (steps 0–3 µs) with a backward step now and then, long enough
        // for several blocks; times near i64::MIN too (saturating slack).
        steps in proptest::collection::vec(proptest::prop_oneof![200 => 0i64..4, 1 => -40i64..0], 0..400),
        start in proptest::prop_oneof![Just(0i64), Just(i64::MIN + 10)],
        // Where the live set changes: anywhere, or at a block's last or first event.
        change_at in proptest::prop_oneof![0usize..450, Just(SCAN_BLOCK - 1), Just(SCAN_BLOCK), Just(2 * SCAN_BLOCK - 1)],
        slack in proptest::prop_oneof![Just(0i64), 0i64..30, Just(-1i64)],
        max_before in proptest::prop_oneof![Just(i64::MIN), -50i64..50],
    ) {
        let t: Vec<i64> = steps.iter().scan(start, |acc, &d| { *acc = acc.saturating_add(d); Some(*acc) }).collect();
        let next_change = t.get(change_at).copied().unwrap_or(i64::MAX);
        let max_t = if max_before == i64::MIN { i64::MIN } else { start.saturating_add(max_before) };
        proptest::prop_assert_eq!(scan_segment(&t, next_change, slack, max_t), scan_by_definition(&t, next_change, slack, max_t));
    }
}

#[test]
fn a_backward_step_between_parallel_pieces_still_sorts_the_job() {
    // The pieces are in time order on their own; the one after the cut starts before the
    // one before it ends, so only the check across the cut sees the step back. Cuts at a
    // chunk edge and inside a chunk (a job starting mid-chunk, pieces of odd length).
    let n = 6 * CHUNK + 7;
    for (start, pieces) in [(0, 2), (0, 3), (5, 2), (CHUNK + 3, 3)] {
        let cut = start + (n - start).div_ceil(pieces);
        let t: Vec<i64> = (0..n as i64)
            .map(|i| if i < cut as i64 { 1000 + 2 * i } else { 997 + 2 * i })
            .collect();
        assert!(t[cut] < t[cut - 1] && t.windows(2).filter(|w| w[1] < w[0]).count() == 1);
        let (tb, mut job) = buffer_and_job(&t);
        job.start = start;
        let mut want: Vec<u32> = t[start..].iter().map(|&ti| ti as u32).collect();
        want.sort();
        for p in [1, pieces] {
            let mut dst = vec![JobEvent::default(); n - start];
            let got = take_events(&job, 1, 1, &tb, &mut dst, p);
            let got: Vec<u32> = dst[..got].iter().map(|e| e.t).collect();
            assert_eq!(got, want, "start {start}, {p} pieces");
        }
    }
}

#[test]
fn equal_times_across_parallel_pieces_keep_file_order() {
    // Equal times on both sides of the cut between pieces: in order, nothing to move.
    let t: Vec<i64> = (0..6 * CHUNK as i64).map(|i| 1000 + i / 3).collect();
    let (tb, job) = buffer_and_job(&t);
    for pieces in [1, 2, 3] {
        let mut dst = vec![JobEvent::default(); t.len()];
        let n = take_events(&job, 1, 1, &tb, &mut dst, pieces);
        assert_eq!(n, t.len());
        assert!(
            dst.iter().zip(&t).all(|(e, &ti)| e.t == ti as u32 && e.pixel == 1),
            "{pieces} pieces"
        );
    }
}
