// The ordering step, mirror of `rpm::cpu::pixel_sort`: a stable counting sort of each job's
// events by cell, so that `period_hist` and `burst_intervals` walk one cell's events in
// (time, file order) with one invocation. The job's events are already in that order, and the
// scatter keeps it: chunks of 256 events are placed one after another, and inside a chunk an
// event's rank is the number of earlier lanes with the same cell (counted with a hash table of
// lane masks, below).
//
// A sorted entry is `vec2(t, (index in job << 1) | polarity)`: the cell is known to the walker,
// and the index orders the refined method's intervals as the CPU walk emits them.
// One workgroup per job (dispatch x = jobs); the maps live in storage, so any box size works.
// `pixel_scatter` runs once per `SCATTER_CHUNKS` chunks of the largest job (`chunk_base`).

@group(0) @binding(2) var<storage, read> events: array<vec2<u32>>;
// [start | cursor]: `pixel_offsets` writes both halves; `pixel_scatter` advances the cursor,
// which ends as the cell's end.
@group(0) @binding(5) var<storage, read_write> offsets: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> sorted: array<vec2<u32>>;

var<workgroup> scan: array<u32, 256>;
var<workgroup> job_size: u32;

// Exclusive prefix sum of the job's per-cell counts: 256 cells at a time, Hillis-Steele inside.
@compute @workgroup_size(256)
fn pixel_offsets(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let job = jobs[wid.x];
    if (lid == 0u) {
        job_size = job.width * job.height;
    }
    let cells = workgroupUniformLoad(&job_size);
    var carry = 0u;
    for (var base = 0u; base < cells; base += WG) {
        let p = base + lid;
        var c = 0u;
        if (p < cells) {
            c = atomicLoad(&offsets[batch.map_len + job.map_offset + p]);
        }
        scan[lid] = c;
        workgroupBarrier();
        for (var d = 1u; d < WG; d <<= 1u) {
            var v = scan[lid];
            if (lid >= d) {
                v += scan[lid - d];
            }
            workgroupBarrier();
            scan[lid] = v;
            workgroupBarrier();
        }
        let start = carry + scan[lid] - c;
        if (p < cells) {
            atomicStore(&offsets[job.map_offset + p], start);
            atomicStore(&offsets[batch.map_len + job.map_offset + p], start);
        }
        carry += scan[WG - 1u];
        workgroupBarrier();
    }
}

// A chunk's lanes meet in a hash table of their cells (workgroup memory): a lane claims its
// cell's slot, sets its own bit in the slot's 256-bit lane mask, and its rank among the
// chunk's events of that cell is the number of lower lanes in the mask, a few popcounts
// instead of a comparison with every earlier lane. 384 slots hold the at most 256 distinct
// cells of a chunk (load ≤ 2/3); 13.5 KiB in all, inside WebGPU's 16 KiB minimum.
const SLOTS: u32 = 384u;
const EMPTY: u32 = 0xffffffffu;
var<workgroup> slot_cell: array<atomic<u32>, 384>;
var<workgroup> slot_lanes: array<atomic<u32>, 3072>;

@compute @workgroup_size(256)
fn pixel_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let job = jobs[wid.x];
    for (var k = lid; k < SLOTS; k += WG) {
        atomicStore(&slot_cell[k], EMPTY);
    }
    for (var k = lid; k < SLOTS * 8u; k += WG) {
        atomicStore(&slot_lanes[k], 0u);
    }
    if (lid == 0u) {
        job_size = job.event_count;
    }
    let n = workgroupUniformLoad(&job_size);
    let first = batch.chunk_base * WG;
    let last = min(n, first + SCATTER_CHUNKS * WG);
    let word = lid >> 5u;
    let bit = 1u << (lid & 31u);
    for (var base = first; base < last; base += WG) {
        let i = base + lid;
        let valid = i < n;
        var e = vec2<u32>(0u, 0u);
        var mine = EMPTY;
        var h = 0u;
        if (valid) {
            e = events[job.event_offset + i];
            mine = e.y >> 1u;
            // Linear probing from a multiplicative hash; a weak exchange may fail spuriously
            // (then the slot is still empty and the lane tries it again).
            h = (mine * 2654435761u) % SLOTS;
            for (var probe = 0u; probe < 4u * SLOTS; probe++) {
                let r = atomicCompareExchangeWeak(&slot_cell[h], EMPTY, mine);
                if (r.exchanged || r.old_value == mine) {
                    break;
                }
                if (r.old_value != EMPTY) {
                    h = (h + 1u) % SLOTS;
                }
            }
            atomicOr(&slot_lanes[h * 8u + word], bit);
        }
        workgroupBarrier();
        let cursor = batch.map_len + job.map_offset + mine;
        if (valid) {
            var rank = countOneBits(atomicLoad(&slot_lanes[h * 8u + word]) & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&slot_lanes[h * 8u + w]));
            }
            let pos = atomicLoad(&offsets[cursor]) + rank;
            sorted[job.event_offset + pos] = vec2<u32>(e.x, (i << 1u) | (e.y & 1u));
        }
        // Every lane has read its cursor and its slot before any lane moves or clears them.
        storageBarrier();
        workgroupBarrier();
        if (valid) {
            atomicAdd(&offsets[cursor], 1u);
            // Each lane clears its own word of its slot; together they clear every set word.
            atomicStore(&slot_lanes[h * 8u + word], 0u);
            atomicStore(&slot_cell[h], EMPTY);
        }
        storageBarrier();
        workgroupBarrier();
    }
}
