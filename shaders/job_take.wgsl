// Jobs as ranges, mirror of `rpm::jobs::ranges::job_take`: a ranged job's slots are its
// candidates, a range of its track's kept events (`kept`, from `job_takes`). One invocation per
// slot tests its candidate against the job's box and span, exactly as the host's take, and
// writes the job event, or a gap (`GAP_PIXEL`) for a candidate the tests reject. The slots of
// a job taken on the host came with the upload and are left as they are.

@compute @workgroup_size(WG)
fn job_take(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_id(wid, nwg, lid);
    if (i >= batch.n_events) {
        return;
    }
    let j = job_of_event(i);
    let job = jobs[j];
    let take = job_takes[j];
    let q = i - job.event_offset;
    if (take.x == HOST_TAKEN || q >= job.event_count) {
        return;
    }
    let k = kept[take.x + q];
    // Unsigned differences: a pixel left of or above the box wraps past its size.
    let lx = (k.y & 0xffffu) - job.x0;
    let ly = (k.y >> 16u) - job.y0;
    let rel = (k.x >> 1u) - take.y;
    if (lx < job.width && ly < job.height && rel - 1u < batch.span) {
        events[i] = vec2<u32>(rel, ((ly * job.width + lx) << 1u) | (k.x & 1u));
    } else {
        events[i] = vec2<u32>(0u, GAP_PIXEL);
    }
}
