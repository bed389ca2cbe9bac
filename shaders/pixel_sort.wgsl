// The ordering step, mirror of `rpm::cpu::pixel_sort`: a stable LSD radix sort of the group's
// event slots keyed on the global cell (`map_offset + cell`), 8 bits a pass, as many passes
// as `map_len` has bits. The slots arrive in (job, time, file) order, so a stable sort leaves
// them in (job, cell, time, file) order: `period_hist` and `burst_intervals` walk one cell's
// events in order with one invocation, wherever the cell's job is.
//
// Each pass is reduce-then-scan: `sort_count` counts the digits of each tile of TILE slots
// (one workgroup a tile), the scan turns the digit-major counts into each (digit, tile)'s first
// output position, and `sort_scatter` re-reads its tile in slot order, WG slots at a time, and
// places each slot at its position plus its rank among the tile's earlier slots of the same
// digit (lane masks and popcounts). No workgroup waits on another, whatever the number of jobs.
//
// The last pass writes `sorted` instead of the next pass's pairs: `vec2(t, (index in job << 1)
// | polarity)`, the index ordering the refined method's intervals as the CPU walk emits them.
// Slots between jobs' events carry the key `map_len` and sort after every event; they are
// not written.

var<workgroup> digit_count: array<atomic<u32>, WG>;
// Per digit, 8 words of lane bits (WG / 32).
var<workgroup> lane_masks: array<atomic<u32>, 2048>;
var<workgroup> digit_base: array<u32, WG>;

fn digit_of(key: u32) -> u32 {
    return (key >> pass_params.shift) & (WG - 1u);
}

@compute @workgroup_size(WG)
fn sort_count(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let tile = group_index(wid, nwg);
    atomicStore(&digit_count[lid], 0u);
    workgroupBarrier();
    for (var k = 0u; k < ITEMS; k++) {
        let i = tile * TILE + k * WG + lid;
        if (i < batch.n_events) {
            atomicAdd(&digit_count[digit_of(pairs_in[i].x)], 1u);
        }
    }
    workgroupBarrier();
    if (tile < pass_params.n_tiles) {
        tile_counts[lid * pass_params.n_tiles + tile] = atomicLoad(&digit_count[lid]);
    }
}

fn emit(p: vec2<u32>, pos: u32) {
    if (pass_params.last == 0u) {
        pairs_out[pos] = p;
        return;
    }
    if (p.x >= batch.map_len) {
        return;
    }
    let job = jobs[job_of_cell(p.x)];
    let e = events[p.y];
    sorted[pos] = vec2<u32>(e.x, ((p.y - job.event_offset) << 1u) | (e.y & 1u));
}

@compute @workgroup_size(WG)
fn sort_scatter(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let tile = group_index(wid, nwg);
    if (tile < pass_params.n_tiles) {
        digit_base[lid] = tile_counts[lid * pass_params.n_tiles + tile];
    }
    for (var w = 0u; w < 8u; w++) {
        atomicStore(&lane_masks[lid * 8u + w], 0u);
    }
    workgroupBarrier();
    let word = lid >> 5u;
    let bit = 1u << (lid & 31u);
    for (var k = 0u; k < ITEMS; k++) {
        let i = tile * TILE + k * WG + lid;
        let valid = i < batch.n_events;
        var p = vec2<u32>(0u, 0u);
        var d = 0u;
        if (valid) {
            p = pairs_in[i];
            d = digit_of(p.x);
            atomicOr(&lane_masks[d * 8u + word], bit);
        }
        workgroupBarrier();
        if (valid) {
            var rank = countOneBits(atomicLoad(&lane_masks[d * 8u + word]) & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&lane_masks[d * 8u + w]));
            }
            emit(p, digit_base[d] + rank);
        }
        workgroupBarrier();
        // Lane `lid` owns digit `lid`: it moves the digit's base past this round's slots and
        // clears the digit's masks for the next round.
        var placed = 0u;
        for (var w = 0u; w < 8u; w++) {
            placed += countOneBits(atomicLoad(&lane_masks[lid * 8u + w]));
            atomicStore(&lane_masks[lid * 8u + w], 0u);
        }
        digit_base[lid] += placed;
        workgroupBarrier();
    }
}
