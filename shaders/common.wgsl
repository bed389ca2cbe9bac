// Shared by every stage: src/gpu/shaders.rs prepends this file to each stage's source, so the
// batch constants, the job table and the job lookups are written once.
//
// Buffers follow src/rpm/jobs.rs byte for byte: `Job` is `JobDesc`, an event is `JobEvent`
// as `vec2<u32>(t, (local pixel << 1) | polarity)`, a job's map cells start at `map_offset`.

// `StageParams` plus the per-dispatch sizes (src/gpu/stages.rs `BatchUniform`).
struct Batch {
    window_start: u32,
    span: u32,
    bins: u32,
    bin_us: u32,
    percentile: u32,
    min_samples: u32,
    n_jobs: u32,
    n_events: u32,
    map_len: u32,
    // `pixel_scatter` only: the first chunk of 256 events this dispatch places.
    chunk_base: u32,
    _pad1: u32,
    _pad2: u32,
}

struct Job {
    x0: u32,
    y0: u32,
    width: u32,
    height: u32,
    event_offset: u32,
    event_count: u32,
    map_offset: u32,
    _pad: u32,
}

const WG: u32 = 256u;

// Software adapters bound the loop iterations of one invocation (llvmpipe stops loops after
// 65 535 iterations in all, nested ones included), so no invocation may loop more than this:
// `pixel_scatter` places at most `SCATTER_CHUNKS` chunks per dispatch, jobs have at most
// `MAX_JOB_CELLS` cells (the host checks), and a walk over a cell with more than
// `WALK_LIMIT` events flags its job, which the host then runs on the CPU.
const SCATTER_CHUNKS: u32 = 128u;
const WALK_LIMIT: u32 = 32768u;

@group(0) @binding(0) var<uniform> batch: Batch;
@group(0) @binding(1) var<storage, read> jobs: array<Job>;

// One invocation per item over a 2-D grid of workgroups (a dimension holds at most 65535).
fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: u32) -> u32 {
    return (wid.y * nwg.x + wid.x) * WG + lid;
}

// The job holding batch event `i`: the last job whose events start at or before `i`. Jobs
// without events share their successor's offset, so the last one is the job that owns `i`.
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
