// Stage 3, mirror of `rpm::cpu::period_hist` (entry `period_hist`) and of `rpm::cpu::rotor_hist`
// (entry `rotor_hist`): the ON-to-ON-across-OFF interval histogram. One invocation per map
// cell walks that cell's events (laid out in time and file order by `pixel_sort`, from
// `offsets[c]` to `offsets[map_len + c]` of `sorted`) with the CPU's state: the last ON, and
// whether an OFF later than it came since. An ON at `t > w0` with a previous ON, an OFF since,
// and `0 < Δ < bins·bin_us` adds 1 to bin `⌊Δ / bin_us⌋`.
// `period_hist` walks the propeller cells (`F > 0`, `F ≥ τ`) into one histogram per job;
// `rotor_hist` walks the cells with a rotor label into one histogram per (job, rotor).

fn walk(c: u32, j: u32, hist_base: u32) {
    if (offsets[batch.map_len + c] - offsets[c] > WALK_LIMIT) {
        atomicOr(&too_long[j], 1u);
        return;
    }
    let range = batch.bins * batch.bin_us;
    var on = 0u;
    var off_since = false;
    for (var q = offsets[c]; q < offsets[batch.map_len + c]; q++) {
        let e = sorted[q];
        let t = e.x;
        if ((e.y & 1u) == 1u) {
            if (on != 0u && off_since && t > batch.window_start) {
                let delta = t - on;
                if (delta > 0u && delta < range) {
                    atomicAdd(&hist[hist_base + delta / batch.bin_us], 1u);
                }
            }
            on = t;
            off_since = false;
        } else if (t > on) {
            off_since = true;
        }
    }
}

@compute @workgroup_size(WG)
fn period_hist(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let c = linear_id(wid, nwg, lid);
    if (c >= batch.map_len) {
        return;
    }
    let j = job_of_cell(c);
    let f = freq[c];
    if (f == 0u || f < thr[j].y) {
        return;
    }
    walk(c, j, j * batch.bins);
}

@compute @workgroup_size(WG)
fn rotor_hist(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let c = linear_id(wid, nwg, lid);
    if (c >= batch.map_len) {
        return;
    }
    let label = labels[c];
    if (label == NO_ROTOR) {
        return;
    }
    let j = job_of_cell(c);
    walk(c, j, (rotor_base[j] + label) * batch.bins);
}
