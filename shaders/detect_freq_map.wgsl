// The event-only detector's stage 1, mirror of `detect::freq_map::step` (the module doc's
// "Per-event arithmetic"): every event of one frame block applied, bit for bit, to its pixel's
// walk state `px_state` and to the current window slot `px_slots[slot_base + cell]`, with the
// tile flag of a recorded period set and the periods counted.
//
// The step is a serial recurrence per pixel and independent across pixels, so the block's
// events (in file order, interleaved over pixels) are first grouped by cell with the RPM
// path's kernels, unchanged, as one job whose box is the whole tile-major map: `freq_map`
// counts each cell's events (one invocation per event), the scan turns the counts into each
// cell's start and end in `sorted` (one workgroup per TILE cells), and the stable LSD radix
// sort (`sort_count`, a scan, `sort_scatter`: one workgroup per TILE events, one pass per 8
// bits of the cell index, 3 for a 1280 × 720 sensor) lays the events out in (cell, file)
// order. `detect_walk` then runs one invocation per map cell (⌈cells / WG⌉ workgroups), each
// walking its cell's events in file order: the longest serial chain is the most events one
// pixel has in one block, a few dozen for a rotor's pixel. A pixel without events does not
// touch its state. Only the counters are atomic (a tile's flag is set by any of its cells,
// the 64-bit period count is summed over cells), so the result is order-free.
//
// Software adapters bound an invocation's loop iterations, so there the walk stops after
// `walk_limit` events and flags `too_long`; the host reports it (only corrupt time stamps
// give a pixel that many events in 33 ms).

const HAVE_ON: u32 = 1u;
const OFF_SINCE: u32 = 2u;

@compute @workgroup_size(WG)
fn detect_walk(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let c = linear_id(wid, nwg, lid);
    if (c >= detect.cells) {
        return;
    }
    let first = offsets[c];
    let end = offsets[detect.cells + c];
    if (end == first) {
        return;
    }
    var st = px_state[c];
    let at = detect.slot_base + c;
    var counts = px_slots[at].x;
    var sum = px_slots[at].y;
    var recorded = 0u;
    let stop = first + min(end - first, detect.walk_limit);
    for (var k = first; k < stop; k++) {
        let e = sorted[k];
        let t = e.x;
        let on = (e.y & 1u) == 1u;
        let pf = st.prev_flags;
        let f = pf & 3u;
        let prev = pf >> 2u;
        let d = t - st.on;
        // A burst start: an ON that does not continue a burst.
        let start = on && f != HAVE_ON;
        let counted = start && f == (HAVE_ON | OFF_SINCE) && d >= detect.min_period && d <= detect.max_period;
        // u32 products wrap as the CPU's `wrapping_mul`; they are used only when counted.
        let diff = select(prev - d, d - prev, d >= prev);
        let steady = counted && prev != 0u && diff * 1000u <= detect.tol_permille * prev;
        let n = min((counts >> 16u) + select(0u, 1u, counted), 0xFFFFu);
        let sc = min((counts & 0xFFFFu) + select(0u, 1u, steady), 0xFFFFu);
        counts = (n << 16u) | sc;
        let add = select(0u, d, counted);
        // Saturating add: a wrapped sum is below either term.
        let s = sum + add;
        sum = select(s, 0xFFFFFFFFu, s < sum);
        st.hit = select(st.hit, t, counted);
        var next = pf | ((f & HAVE_ON) << 1u);
        if (on) {
            next = pf;
        }
        if (start) {
            next = select(0u, d << 2u, counted) | HAVE_ON;
            st.on = t;
        }
        st.prev_flags = next;
        recorded += select(0u, 1u, counted);
    }
    px_state[c] = st;
    px_slots[at] = vec2<u32>(counts, sum);
    if (recorded != 0u) {
        atomicOr(&tile_flags[detect.flag_base + (c >> detect.tile_cell_shift)], 1u);
        let old = atomicAdd(&detect_periods[0], recorded);
        if (old + recorded < old) {
            atomicAdd(&detect_periods[1], 1u);
        }
    }
    if (end - first > detect.walk_limit) {
        atomicOr(&too_long[0], 1u);
    }
}
