// Stage 1, mirror of `rpm::cpu::freq_map`: per job cell, the events in the window `W`
// (`t > window_start`, both polarities). It also counts every event of the cell (look-back
// included) for the scan that lays each cell's events out, and writes each slot's sort key:
// its global cell, or `map_len` for a slot between jobs' events (it sorts after every event).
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
    // Slots between jobs' events (candidates a job's box or span test rejected) belong to no job.
    let job = jobs[job_of_event(i)];
    var key = batch.map_len;
    if (i - job.event_offset < job.event_count) {
        let e = events[i];
        let cell = job.map_offset + (e.y >> 1u);
        key = cell;
        atomicAdd(&offsets[batch.map_len + cell], 1u);
        if (e.x > batch.window_start) {
            atomicAdd(&freq[cell], 1u);
        }
    }
    pairs_out[i] = vec2<u32>(key, i);
}
