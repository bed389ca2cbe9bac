// The refined method's input, mirror of `rpm::refined::burst_intervals`: per cell where
// `F > 0` and `F ≥ τ` (the refined threshold), ON bursts closed by an OFF; an interval is the
// time between consecutive burst centres. Kept in integers, doubled, so they are exact:
// `c2 = first + last` (twice the centre), `d2 = c2 − previous c2`; counted when the centre is
// in `W` (`c2 > 2·w0`) and `0 < d2 < 2·range`. Each invocation walks one piece of one cell
// (`cell_walk.wgsl`); each interval goes to its job's region (`event_offset + slot`) as
// `vec4(index of the closing OFF in the job, c2, d2, local cell)`, and the host orders a job's
// intervals by that index, which is the CPU walk's order. `compact_intervals` then moves each
// job's intervals to its start in `intervals_compact` (from a scan of the counts), so the host
// reads back only the intervals, not every slot.

@compute @workgroup_size(WG)
fn burst_intervals(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = piece_of(linear_id(wid, nwg, lid));
    if (!p.valid || !is_propeller_cell(p.cell, p.job)) {
        return;
    }
    let c = p.cell;
    let j = p.job;
    let s = burst_state(c, p.q0);
    if (!s.ok) {
        atomicOr(&too_long[j], 1u);
        return;
    }
    let job = jobs[j];
    let range2 = 2u * batch.bins * batch.bin_us;
    let w0_2 = 2u * batch.window_start;
    var first = s.first;
    var last = s.last;
    var prev2 = s.prev2;
    for (var q = p.q0; q < p.q1; q++) {
        let e = sorted[q];
        if ((e.y & 1u) == 1u) {
            if (first == 0u) {
                first = e.x;
            }
            last = e.x;
        } else if (first != 0u) {
            let c2 = first + last;
            if (prev2 > 0u && c2 > w0_2 && c2 > prev2) {
                let d2 = c2 - prev2;
                if (d2 < range2) {
                    let slot = atomicAdd(&interval_count[j], 1u);
                    intervals[job.event_offset + slot] = vec4<u32>(e.y >> 1u, c2, d2, c - job.map_offset);
                }
            }
            prev2 = c2;
            first = 0u;
        }
    }
}

// One workgroup per sort tile (TILE events of one job): the tile's share of its job's intervals.
@compute @workgroup_size(WG)
fn compact_intervals(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = group_index(wid, nwg);
    if (w >= batch.n_sort_tiles) {
        return;
    }
    let tile = sort_tiles[w];
    let count = atomicLoad(&interval_count[tile.job]);
    if (tile.first >= count) {
        return;
    }
    let base = atomicLoad(&interval_count[batch.n_jobs + tile.job]);
    let region = jobs[tile.job].event_offset;
    for (var k = 0u; k < ITEMS; k++) {
        let i = tile.first + k * WG + lid;
        if (i < count) {
            intervals_compact[base + i] = intervals[region + i];
        }
    }
}
