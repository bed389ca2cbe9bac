//! The two filter-and-pack loops of job building, where most of its time goes: a track keeps
//! the events inside its union box (`keep`), a finishing job takes its own from those
//! (`take`). Each has a scalar loop and, on x86-64 CPUs with AVX-512 (F and VL), a 4-lane loop
//! (256-bit vectors: 512-bit ones lowered the clock for the decoder beside them) that packs
//! with compress instructions; both write the same values to the same first slots, return the
//! same count and carry the same `CandidateOrder` (`tests` below compare them on random
//! input). Slots past the count are scratch: the scalar loop leaves rejected candidates there,
//! the vector loop whole vectors; no caller reads them. Setting `ROTORCAST_SCALAR_LOOPS=1` runs
//! the scalar loops everywhere (to compare the two on one machine).

use super::layout::JobEvent;

/// Largest |time| a kept event stores as is, µs (2⁶¹, ≈ 73 000 years); further times are
/// clamped, which keeps them outside every job span exactly as the true time was.
pub(crate) const KEPT_T_LIMIT: i64 = 1 << 61;

/// A kept event's time word: `t << 1 | on`, `t` clamped to ±[`KEPT_T_LIMIT`].
#[inline]
pub(crate) fn kept_time(t: i64, on: bool) -> i64 {
    (t.clamp(-KEPT_T_LIMIT, KEPT_T_LIMIT) << 1) | on as i64
}

/// A kept event's pixel word: `x | y << 16`.
#[inline]
pub(crate) fn kept_xy(x: u16, y: u16) -> u32 {
    x as u32 | (y as u32) << 16
}

/// Whether pixel `(x, y)` lies in `rect` = (x0, y0, width, height): one comparison per axis
/// (unsigned wrap-around), no branch.
#[inline]
pub(crate) fn in_rect((x0, y0, w, h): (u32, u32, u32, u32), x: u16, y: u16) -> bool {
    ((x as u32).wrapping_sub(x0) < w) & ((y as u32).wrapping_sub(y0) < h)
}

/// What a job takes: candidates inside its box (`width × height` at `x0, y0`) with time in
/// `t_lo + 1 ..= t_lo + span`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TakeBox {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    pub t_lo: i64,
    pub span: u64,
}

/// Which loops run: 0 not decided yet, 1 scalar, 2 vector.
static LOOPS: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The environment variable that makes every run use the scalar loops (any value but empty or
/// `0`), to compare the two on one machine.
pub const SCALAR_LOOPS_ENV: &str = "ROTORCAST_SCALAR_LOOPS";

/// Whether this CPU has the vector loops' instructions (AVX-512 F and VL).
pub fn vector_loops_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the vector loops run: where the CPU has them, unless [`SCALAR_LOOPS_ENV`] is set or
/// [`set_vector_loops`] turned them off. Decided once, then one atomic load per call.
#[inline]
pub fn vector_loops() -> bool {
    use std::sync::atomic::Ordering::Relaxed;
    match LOOPS.load(Relaxed) {
        1 => false,
        2 => true,
        _ => {
            let scalar =
                std::env::var_os(SCALAR_LOOPS_ENV).is_some_and(|v| !v.is_empty() && v != "0");
            let on = vector_loops_available() && !scalar;
            LOOPS.store(1 + on as u8, Relaxed);
            on
        }
    }
}

/// Turn the vector loops on (where the CPU has them) or off, for the whole process: the bench
/// measures the scalar loops beside them in one run. Results are the same either way.
pub fn set_vector_loops(on: bool) {
    LOOPS.store(1 + (on && vector_loops_available()) as u8, std::sync::atomic::Ordering::Relaxed);
}

/// Keep the events (file order) inside `rect`: their time and pixel words go to the first slots
/// of `out_t` and `out_xy`, which have room for every event. Returns how many were kept.
pub(crate) fn keep(
    rect: (u32, u32, u32, u32),
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[u8],
    out_t: &mut [i64],
    out_xy: &mut [u32],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if vector_loops() {
        // SAFETY: vector_loops() is true only where vector_loops_available() found AVX-512 F and VL.
        return unsafe { keep_avx512(rect, t, x, y, p, out_t, out_xy) };
    }
    keep_scalar(rect, t, x, y, p, out_t, out_xy)
}

/// [`keep`], one event at a time. Every event is stored and the count advances only when it
/// belongs: no branch to mispredict.
pub(crate) fn keep_scalar(
    rect: (u32, u32, u32, u32),
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[u8],
    out_t: &mut [i64],
    out_xy: &mut [u32],
) -> usize {
    let n = t.len();
    let (x, y, p) = (&x[..n], &y[..n], &p[..n]);
    let (out_t, out_xy) = (&mut out_t[..n], &mut out_xy[..n]);
    let mut fill = 0;
    for j in 0..n {
        out_t[fill] = kept_time(t[j], p[j] != 0);
        out_xy[fill] = kept_xy(x[j], y[j]);
        fill += in_rect(rect, x[j], y[j]) as usize;
    }
    fill
}

/// Whether a job's candidates run in time order, carried from piece to piece of its take: a
/// job whose candidates all do needs no sort (its events are a subsequence of them), so the
/// check rides along with the loads `take` makes anyway instead of a second pass over the
/// taken events (a large job's events no longer sit in cache by then).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct CandidateOrder {
    /// Time word of the last candidate seen (`i64::MIN` before the first).
    pub last: i64,
    /// No candidate so far had an earlier time than the one before it.
    pub ascending: bool,
}

impl CandidateOrder {
    /// Before the first candidate of a job (or after the candidate whose time word is `last`).
    pub fn after(last: i64) -> CandidateOrder {
        CandidateOrder { last, ascending: true }
    }
}

/// Whether time word `next` steps back in time from time word `prev`: `t_next < t_prev`, read
/// off `t << 1 | on` without shifting (`2·t_prev > 2·t_next + on` exactly when `t_prev > t_next`).
#[inline]
fn steps_back(prev: i64, next: i64) -> bool {
    (prev & !1) > next
}

/// Take a job's candidates (time and pixel words of kept events, file order): those in `b`,
/// job-relative ([`JobEvent`]), go to the first slots of `dst`, which has room for every
/// candidate. Returns how many; `order` is carried over these candidates.
pub(crate) fn take(
    b: &TakeBox,
    t_on: &[i64],
    xy: &[u32],
    dst: &mut [JobEvent],
    order: &mut CandidateOrder,
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if vector_loops() {
        // SAFETY: vector_loops() is true only where vector_loops_available() found AVX-512 F and VL.
        return unsafe { take_avx512(b, t_on, xy, dst, order) };
    }
    take_scalar(b, t_on, xy, dst, order)
}

/// [`take`], one candidate at a time, branch-free as [`keep_scalar`]. `lx < width` and
/// `ly < height` with `width · height ≤ 2³¹` (the builder's job box) keep the index `<< 1`
/// inside `u32`.
pub(crate) fn take_scalar(
    b: &TakeBox,
    t_on: &[i64],
    xy: &[u32],
    dst: &mut [JobEvent],
    order: &mut CandidateOrder,
) -> usize {
    let n = t_on.len();
    let (xy, dst) = (&xy[..n], &mut dst[..n]);
    let mut fill = 0;
    let (mut last, mut back) = (order.last, false);
    for j in 0..n {
        let (lx, ly) = ((xy[j] & 0xffff).wrapping_sub(b.x0), (xy[j] >> 16).wrapping_sub(b.y0));
        let rel = (t_on[j] >> 1).wrapping_sub(b.t_lo) as u64;
        let inside = (lx < b.width) & (ly < b.height) & (rel.wrapping_sub(1) < b.span);
        dst[fill] = JobEvent {
            t: rel as u32,
            pixel: (ly.wrapping_mul(b.width).wrapping_add(lx) << 1) | (t_on[j] & 1) as u32,
        };
        fill += inside as usize;
        back |= steps_back(last, t_on[j]);
        last = t_on[j];
    }
    *order = CandidateOrder { last, ascending: order.ascending & !back };
    fill
}

/// [`keep`] four events at a time: the vector's kept lanes are packed to its front and the
/// whole vector stored at the fill position (which never passes the events read, so the store
/// stays inside the `n` slots); the last < 4 events go through [`keep_scalar`].
///
/// # Safety
/// The CPU must support AVX-512 F and VL.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl")]
unsafe fn keep_avx512(
    rect: (u32, u32, u32, u32),
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[u8],
    out_t: &mut [i64],
    out_xy: &mut [u32],
) -> usize {
    use std::arch::x86_64::*;
    let n = t.len();
    let (x, y, p) = (&x[..n], &y[..n], &p[..n]);
    let (out_t, out_xy) = (&mut out_t[..n], &mut out_xy[..n]);
    let (x0, y0) = (_mm_set1_epi32(rect.0 as i32), _mm_set1_epi32(rect.1 as i32));
    let (w, h) = (_mm_set1_epi32(rect.2 as i32), _mm_set1_epi32(rect.3 as i32));
    let (lo, hi, one) = (
        _mm256_set1_epi64x(-KEPT_T_LIMIT),
        _mm256_set1_epi64x(KEPT_T_LIMIT),
        _mm256_set1_epi64x(1),
    );
    let mut fill = 0;
    let mut j = 0;
    while j + 4 <= n {
        // SAFETY: lanes j .. j + 4 of each input are in bounds (j + 4 ≤ n); the stores write
        // slots fill .. fill + 4 with fill ≤ j, so inside the n slots of each output.
        unsafe {
            let tv = _mm256_loadu_si256(t.as_ptr().add(j).cast());
            let xv = _mm_cvtepu16_epi32(_mm_loadl_epi64(x.as_ptr().add(j).cast()));
            let yv = _mm_cvtepu16_epi32(_mm_loadl_epi64(y.as_ptr().add(j).cast()));
            let pv = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(
                p.as_ptr().add(j).cast::<i32>().read_unaligned(),
            ));
            let on = _mm256_maskz_mov_epi64(_mm256_test_epi64_mask(pv, pv), one);
            let t_on = _mm256_or_si256(
                _mm256_slli_epi64::<1>(_mm256_min_epi64(_mm256_max_epi64(tv, lo), hi)),
                on,
            );
            let xy = _mm_or_si128(xv, _mm_slli_epi32::<16>(yv));
            let inside = _mm_cmplt_epu32_mask(_mm_sub_epi32(xv, x0), w)
                & _mm_cmplt_epu32_mask(_mm_sub_epi32(yv, y0), h);
            _mm256_storeu_si256(
                out_t.as_mut_ptr().add(fill).cast(),
                _mm256_maskz_compress_epi64(inside, t_on),
            );
            _mm_storeu_si128(
                out_xy.as_mut_ptr().add(fill).cast(),
                _mm_maskz_compress_epi32(inside, xy),
            );
            fill += inside.count_ones() as usize;
        }
        j += 4;
    }
    fill + keep_scalar(
        rect,
        &t[j..],
        &x[j..],
        &y[j..],
        &p[j..],
        &mut out_t[fill..],
        &mut out_xy[fill..],
    )
}

/// [`take`] four candidates at a time, packed and stored as in [`keep_avx512`]; the last < 4
/// go through [`take_scalar`]. The order check compares each lane with the lane before it
/// (the previous vector's last lane for the first).
///
/// # Safety
/// The CPU must support AVX-512 F and VL.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl")]
unsafe fn take_avx512(
    b: &TakeBox,
    t_on: &[i64],
    xy: &[u32],
    dst: &mut [JobEvent],
    order: &mut CandidateOrder,
) -> usize {
    use std::arch::x86_64::*;
    let n = t_on.len();
    let (xy, dst) = (&xy[..n], &mut dst[..n]);
    let (x0, y0) = (_mm_set1_epi32(b.x0 as i32), _mm_set1_epi32(b.y0 as i32));
    let (w, h) = (_mm_set1_epi32(b.width as i32), _mm_set1_epi32(b.height as i32));
    let (t_lo, span) = (_mm256_set1_epi64x(b.t_lo), _mm256_set1_epi64x(b.span as i64));
    let (one, low16, low32) =
        (_mm256_set1_epi64x(1), _mm_set1_epi32(0xffff), _mm256_set1_epi64x(0xffff_ffff));
    let mut prev = _mm256_set1_epi64x(order.last);
    let mut back: __mmask8 = 0;
    let mut fill = 0;
    let mut j = 0;
    while j + 4 <= n {
        // SAFETY: as in keep_avx512 (the loads read lanes j .. j + 4 < n of `t_on` and `xy`;
        // the store writes slots fill .. fill + 4 with fill ≤ j of the n in `dst`); a JobEvent
        // is `#[repr(C)]` two u32 (`t` first, 8 bytes, no padding), so on little-endian x86-64
        // four of them are exactly the four 64-bit lanes `t | pixel << 32` stored at `fill`.
        unsafe {
            let tv = _mm256_loadu_si256(t_on.as_ptr().add(j).cast());
            let v = _mm_loadu_si128(xy.as_ptr().add(j).cast());
            let lx = _mm_sub_epi32(_mm_and_si128(v, low16), x0);
            let ly = _mm_sub_epi32(_mm_srli_epi32::<16>(v), y0);
            let rel = _mm256_sub_epi64(_mm256_srai_epi64::<1>(tv), t_lo);
            let inside = _mm_cmplt_epu32_mask(lx, w)
                & _mm_cmplt_epu32_mask(ly, h)
                & _mm256_cmplt_epu64_mask(_mm256_sub_epi64(rel, one), span);
            let on = _mm256_cvtepi64_epi32(_mm256_and_si256(tv, one));
            let pixel =
                _mm_or_si128(_mm_slli_epi32::<1>(_mm_add_epi32(_mm_mullo_epi32(ly, w), lx)), on);
            let ev = _mm256_or_si256(
                _mm256_and_si256(rel, low32),
                _mm256_slli_epi64::<32>(_mm256_cvtepu32_epi64(pixel)),
            );
            _mm256_storeu_si256(
                dst.as_mut_ptr().add(fill).cast(),
                _mm256_maskz_compress_epi64(inside, ev),
            );
            fill += inside.count_ones() as usize;
            // Lane i against lane i − 1: [prev₃, tv₀, tv₁, tv₂] (steps_back, four at a time).
            let before = _mm256_alignr_epi64::<3>(tv, prev);
            back |= _mm256_cmpgt_epi64_mask(_mm256_andnot_si256(one, before), tv);
            prev = tv;
        }
        j += 4;
    }
    if j > 0 {
        *order = CandidateOrder { last: t_on[j - 1], ascending: order.ascending & (back == 0) };
    }
    fill + take_scalar(b, &t_on[j..], &xy[j..], &mut dst[fill..], order)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Slots past the `n` an output may use: they must stay as they were.
    const GUARD: usize = 8;
    const SENTINEL_T: i64 = 0x5a5a_5a5a_5a5a_5a5a;
    const SENTINEL_XY: u32 = 0xa5a5_a5a5;

    /// A time base shared by the events and the span: around 0, negative, and next to the clamp
    /// on either side (so arithmetic shifts and the clamp are met inside a span).
    fn base() -> impl Strategy<Value = i64> {
        prop_oneof![Just(0i64), Just(-1000), Just(KEPT_T_LIMIT - 950), Just(-KEPT_T_LIMIT - 950)]
    }

    /// Events around a box, times around a span at base `c` (with clamp edges and extremes), random
    /// polarity bytes; `n` from 0 so that every tail length (0–3) is met.
    fn events(c: i64) -> impl Strategy<Value = (Vec<i64>, Vec<u16>, Vec<u16>, Vec<u8>)> {
        (0usize..70).prop_flat_map(move |n| {
            let edges = vec![KEPT_T_LIMIT, -KEPT_T_LIMIT, KEPT_T_LIMIT + 1, -KEPT_T_LIMIT - 1, i64::MAX, i64::MIN];
            let t = prop::collection::vec(
                prop_oneof![16 => (900i64..1000).prop_map(move |t| t.wrapping_add(c)), 1 => prop::sample::select(edges), 1 => any::<i64>()],
                n,
            );
            let x = prop::collection::vec(prop_oneof![8 => 90u16..130, 1 => any::<u16>()], n);
            let y = prop::collection::vec(prop_oneof![8 => 40u16..80, 1 => any::<u16>()], n);
            let p = prop::collection::vec(prop_oneof![Just(0u8), Just(1u8), any::<u8>()], n);
            (t, x, y, p)
        })
    }

    /// What `take` must give, from its definition.
    fn take_by_definition(b: &TakeBox, t_on: &[i64], xy: &[u32]) -> Vec<JobEvent> {
        (0..t_on.len())
            .filter_map(|j| {
                let (x, y, t) =
                    ((xy[j] & 0xffff) as i128, (xy[j] >> 16) as i128, (t_on[j] >> 1) as i128);
                let (lx, ly, rel) = (x - b.x0 as i128, y - b.y0 as i128, t - b.t_lo as i128);
                let inside = (0..b.width as i128).contains(&lx)
                    && (0..b.height as i128).contains(&ly)
                    && rel >= 1
                    && rel <= b.span as i128;
                let pixel = ((ly * b.width as i128 + lx) as u32) << 1 | (t_on[j] & 1) as u32;
                inside.then_some(JobEvent { t: rel as u32, pixel })
            })
            .collect()
    }

    /// Run `keep` through `f` into guarded outputs; the guard slots must be untouched.
    fn guarded_keep(
        n: usize,
        f: impl FnOnce(&mut [i64], &mut [u32]) -> usize,
    ) -> (usize, Vec<i64>, Vec<u32>) {
        let (mut t, mut xy) = (vec![SENTINEL_T; n + GUARD], vec![SENTINEL_XY; n + GUARD]);
        let kept = f(&mut t[..n], &mut xy[..n]);
        assert!(
            t[n..].iter().all(|&v| v == SENTINEL_T) && xy[n..].iter().all(|&v| v == SENTINEL_XY),
            "keep wrote past its slots"
        );
        (kept, t, xy)
    }

    /// Run `take` through `f` into a guarded output; the guard slots must be untouched.
    fn guarded_take(n: usize, f: impl FnOnce(&mut [JobEvent]) -> usize) -> (usize, Vec<JobEvent>) {
        let sentinel = JobEvent { t: SENTINEL_XY, pixel: SENTINEL_XY };
        let mut d = vec![sentinel; n + GUARD];
        let taken = f(&mut d[..n]);
        assert!(d[n..].iter().all(|&e| e == sentinel), "take wrote past its slots");
        (taken, d)
    }

    proptest! {
        // Cheap cases: enough of them that the box and span edges are met often.
        #![proptest_config(ProptestConfig::with_cases(2048))]
        #[test]
        fn vector_and_scalar_loops_keep_and_take_the_same_events(
            (c, (t, x, y, p)) in base().prop_flat_map(|c| (Just(c), events(c))),
            rect in (85u32..110, 35u32..60, 0u32..40, 0u32..40),
            take_rect in (85u32..110, 35u32..60, 0u32..40, 0u32..40),
            // Mostly short spans ending among the events; sometimes one that starts 2³² µs
            // before them, so that job-relative times are truncated to u32.
            (t_lo, span) in prop_oneof![8 => (880i64..960, 0u64..100), 1 => (880i64 - (1 << 32)..960 - (1 << 32), Just(1u64 << 33))],
            // The carried-in time word against the first candidate's: at, before and after
            // it, on either polarity.
            carry_step in -3i64..3,
            // Times in file order as drawn (0), sorted (1: a stream without backward steps), or
            // sorted but for one step back at `step_at` (2: within a vector or across two).
            order in 0u8..3,
            step_at in prop_oneof![0usize..70, (0usize..18).prop_map(|k| 4 * k)],
        ) {
            let mut t = t;
            if order > 0 {
                t.sort();
            }
            if order == 2 && step_at > 0 && step_at < t.len() {
                // Everything from `step_at` on moves back, before every time ahead of it (the
                // times span 100 µs), so the candidates that take keeps step back once too.
                let back = t[step_at].saturating_sub(t[step_at - 1]).saturating_add(1000);
                for ti in &mut t[step_at..] {
                    *ti = ti.saturating_sub(back);
                }
            }
            let n = t.len();
            let (kept, st, sxy) = guarded_keep(n, |ot, oxy| keep_scalar(rect, &t, &x, &y, &p, ot, oxy));
            let expect: Vec<(i64, u32)> = (0..n)
                .filter(|&j| in_rect(rect, x[j], y[j]))
                .map(|j| (kept_time(t[j], p[j] != 0), kept_xy(x[j], y[j])))
                .collect();
            prop_assert_eq!(st[..kept].iter().copied().zip(sxy[..kept].iter().copied()).collect::<Vec<_>>(), expect);
            // Take from everything kept, with the span at the same time base as the events.
            let tb = TakeBox { x0: take_rect.0, y0: take_rect.1, width: take_rect.2, height: take_rect.3, t_lo: t_lo.wrapping_add(c), span };
            // The order check, also carried in from a candidate before these (`carry`).
            let carry = st[..kept].first().map_or(i64::MIN, |&t0| t0.wrapping_add(carry_step));
            let mut order = CandidateOrder::after(carry);
            let (taken, sd) = guarded_take(kept, |d| take_scalar(&tb, &st[..kept], &sxy[..kept], d, &mut order));
            prop_assert_eq!(&sd[..taken], &take_by_definition(&tb, &st[..kept], &sxy[..kept])[..]);
            let times: Vec<i64> = std::iter::once(carry >> 1).chain(st[..kept].iter().map(|&w| w >> 1)).collect();
            prop_assert_eq!(order, CandidateOrder { last: if kept > 0 { st[kept - 1] } else { carry }, ascending: times.is_sorted() });
            if vector_loops_available() {
                // SAFETY: the CPU has AVX-512 F and VL (checked just above).
                let (vkept, vt, vxy) = guarded_keep(n, |ot, oxy| unsafe { keep_avx512(rect, &t, &x, &y, &p, ot, oxy) });
                prop_assert_eq!(vkept, kept);
                prop_assert_eq!(&vt[..kept], &st[..kept]);
                prop_assert_eq!(&vxy[..kept], &sxy[..kept]);
                let mut vorder = CandidateOrder::after(carry);
                // SAFETY: as above.
                let (vtaken, vd) = guarded_take(kept, |d| unsafe { take_avx512(&tb, &st[..kept], &sxy[..kept], d, &mut vorder) });
                prop_assert_eq!(vtaken, taken);
                prop_assert_eq!(&vd[..taken], &sd[..taken]);
                prop_assert_eq!(vorder, order);
            }
        }
    }
}
