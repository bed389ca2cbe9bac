// The ordering step, mirror of `rpm::cpu::pixel_sort`: a stable counting sort of each job's
// events by cell, so that `period_hist` and `burst_intervals` walk one cell's events in
// (time, file order) with one invocation. The job's events are already in that order, and the
// scatter keeps it: chunks of 256 events are placed one after another, and inside a chunk an
// event's rank is the number of earlier lanes with the same cell.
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
var<workgroup> lane_cell: array<u32, 256>;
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

@compute @workgroup_size(256)
fn pixel_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let job = jobs[wid.x];
    if (lid == 0u) {
        job_size = job.event_count;
    }
    let n = workgroupUniformLoad(&job_size);
    let first = batch.chunk_base * WG;
    let last = min(n, first + SCATTER_CHUNKS * WG);
    for (var base = first; base < last; base += WG) {
        let i = base + lid;
        let valid = i < n;
        var e = vec2<u32>(0u, 0u);
        var mine = 0xffffffffu;
        if (valid) {
            e = events[job.event_offset + i];
            mine = e.y >> 1u;
        }
        lane_cell[lid] = mine;
        workgroupBarrier();
        var rank = 0u;
        for (var k = 0u; k < lid; k++) {
            rank += select(0u, 1u, lane_cell[k] == mine);
        }
        let cursor = batch.map_len + job.map_offset + mine;
        if (valid) {
            let pos = atomicLoad(&offsets[cursor]) + rank;
            sorted[job.event_offset + pos] = vec2<u32>(e.x, (i << 1u) | (e.y & 1u));
        }
        // Every lane has read its cursor before any lane moves one.
        storageBarrier();
        workgroupBarrier();
        if (valid) {
            atomicAdd(&offsets[cursor], 1u);
        }
        storageBarrier();
        workgroupBarrier();
    }
}
