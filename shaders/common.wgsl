// Shared by every stage, after the prelude that src/gpu/interface.rs generates (constants,
// `Batch`, `Pass`, `Job` and the stage's bindings): invocation ids, the job lookups and the
// workgroup scan are written once here.

// One invocation per item over a 2-D grid of workgroups (a dimension holds at most 65535).
fn group_index(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.y * nwg.x + wid.x;
}

fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return group_index(wid, nwg) * WG + lid;
}

// The job holding batch event `i`: the last job whose events start at or before `i` (a job's
// slots run to the next job's start; those past its `event_count` are gaps that no stage reads,
// and inside a ranged job's `event_count` a candidate its take rejected is a `GAP_PIXEL` slot).
fn job_of_event(i: u32) -> u32 {
    var lo = 0u;
    var hi = batch.n_jobs;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (jobs[mid].event_offset <= i) { lo = mid; } else { hi = mid; }
    }
    return lo;
}

// The job holding map cell `c` (same rule over `map_offset`; empty boxes own no cell).
fn job_of_cell(c: u32) -> u32 {
    var lo = 0u;
    var hi = batch.n_jobs;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (jobs[mid].map_offset <= c) { lo = mid; } else { hi = mid; }
    }
    return lo;
}

var<workgroup> lane_values: array<u32, WG>;

// Inclusive prefix sum of `v` over the workgroup's lanes (Hillis-Steele, log2(WG) steps).
// Call it from uniform control flow: every lane must reach its barriers.
fn workgroup_inclusive_sum(lid: u32, v: u32) -> u32 {
    workgroupBarrier();
    lane_values[lid] = v;
    workgroupBarrier();
    var acc = v;
    for (var d = 1u; d < WG; d <<= 1u) {
        if (lid >= d) {
            acc += lane_values[lid - d];
        }
        workgroupBarrier();
        lane_values[lid] = acc;
        workgroupBarrier();
    }
    return acc;
}
