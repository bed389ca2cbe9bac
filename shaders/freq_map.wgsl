// Stage 1, mirror of `rpm::cpu::freq_map`: per job cell, the events in the window `W`
// (`t > window_start`, both polarities). It also counts every event of the cell (look-back
// included) for the scan that lays each cell's events out in `sorted`.
// One invocation per event slot; counts are integer atomics, so the result is order-free.

@compute @workgroup_size(WG)
fn freq_map(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_id(wid, nwg, lid);
    if (i >= batch.n_events) {
        return;
    }
    // Slots past a job's events (candidates the host's take rejected) belong to no job.
    let job = jobs[job_of_event(i)];
    if (i - job.event_offset >= job.event_count) {
        return;
    }
    let e = events[i];
    // A ranged job's candidate that its box or span test rejected (`job_take`).
    if (e.y == GAP_PIXEL) {
        return;
    }
    let cell = job.map_offset + (e.y >> 1u);
    atomicAdd(&offsets[batch.map_len + cell], 1u);
    if (e.x > batch.window_start) {
        atomicAdd(&freq[cell], 1u);
    }
}
