// Stage 3, mirror of `rpm::cpu::period_hist` (entry `period_hist`) and of `rpm::cpu::rotor_hist`
// (entry `rotor_hist`): the ON-to-ON-across-OFF interval histogram. Each invocation walks one
// piece of one map cell's events (`cell_walk.wgsl`) with the CPU's state: the last ON, and
// whether an OFF later than it came since. An ON at `t > w0` with a previous ON, an OFF since,
// and `0 < Δ < bins·bin_us` adds 1 to bin `⌊Δ / bin_us⌋`. `period_hist` walks the propeller
// cells (`F > 0`, `F ≥ τ`) into one histogram per job; `rotor_hist` walks the cells with a
// rotor label into one histogram per (job, rotor). Counts are integer atomics: order-free.

fn walk(p: Piece, hist_base: u32) {
    let s = period_state(p.cell, p.q0);
    if (!s.ok) {
        atomicOr(&too_long[p.job], 1u);
        return;
    }
    let range = batch.bins * batch.bin_us;
    var on = s.on;
    var off_since = s.off_since;
    for (var q = p.q0; q < p.q1; q++) {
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
    let p = piece_of(linear_id(wid, nwg, lid));
    if (p.valid && is_propeller_cell(p.cell, p.job)) {
        walk(p, p.job * batch.bins);
    }
}

@compute @workgroup_size(WG)
fn rotor_hist(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let p = piece_of(linear_id(wid, nwg, lid));
    if (p.valid && labels[p.cell] != NO_ROTOR) {
        walk(p, (rotor_base[p.job] + labels[p.cell]) * batch.bins);
    }
}
