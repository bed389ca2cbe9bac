// Stage 2, mirror of `rpm::cpu::threshold`: `τ = v[⌈pct·|A|/100⌉]`, the nearest-rank
// percentile of the job's active counts, by an exact radix select (four passes of 8 bits, a
// 256-bin histogram in workgroup memory), then `|A|`, `|P|` and `ΣF` (the window's events).
// Output per job: `vec4(|A|, τ, |P|, ΣF)`; all zero when no cell is active.
// One workgroup per job; the map is read from storage, so any box size works.

@group(0) @binding(3) var<storage, read> freq: array<u32>;
@group(0) @binding(7) var<storage, read_write> thr: array<vec4<u32>>;

var<workgroup> digits: array<atomic<u32>, 256>;
var<workgroup> active_sum: array<atomic<u32>, 3>;
var<workgroup> shared_u32: u32;
var<workgroup> prefix_rank: vec2<u32>;

@compute @workgroup_size(256)
fn threshold(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let job = jobs[wid.x];
    if (lid == 0u) {
        shared_u32 = job.width * job.height;
        atomicStore(&active_sum[0], 0u);
        atomicStore(&active_sum[1], 0u);
        atomicStore(&active_sum[2], 0u);
    }
    let cells = workgroupUniformLoad(&shared_u32);
    let mo = job.map_offset;
    var n_act = 0u;
    var sum = 0u;
    for (var p = lid; p < cells; p += WG) {
        let f = freq[mo + p];
        n_act += select(0u, 1u, f > 0u);
        sum += f;
    }
    atomicAdd(&active_sum[0], n_act);
    atomicAdd(&active_sum[1], sum);
    workgroupBarrier();
    if (lid == 0u) {
        shared_u32 = atomicLoad(&active_sum[0]);
    }
    let n_active = workgroupUniformLoad(&shared_u32);
    if (n_active == 0u) {
        if (lid == 0u) {
            thr[wid.x] = vec4<u32>(0u, 0u, 0u, 0u);
        }
        return;
    }
    // ⌈pct·|A|/100⌉ without overflow: pct·(100q + r) = 100·pct·q + pct·r.
    let pct = batch.percentile;
    let q = n_active / 100u;
    let r = n_active % 100u;
    if (lid == 0u) {
        prefix_rank = vec2<u32>(0u, max(pct * q + (pct * r + 99u) / 100u, 1u));
    }
    for (var round = 0u; round < 4u; round++) {
        let shift = 24u - 8u * round;
        atomicStore(&digits[lid], 0u);
        let pr = workgroupUniformLoad(&prefix_rank);
        for (var p = lid; p < cells; p += WG) {
            let f = freq[mo + p];
            if (f > 0u && (round == 0u || (f >> (shift + 8u)) == pr.x)) {
                atomicAdd(&digits[(f >> shift) & 255u], 1u);
            }
        }
        workgroupBarrier();
        if (lid == 0u) {
            var below = 0u;
            for (var b = 0u; b < 256u; b++) {
                let c = atomicLoad(&digits[b]);
                if (below + c >= pr.y) {
                    prefix_rank = vec2<u32>((pr.x << 8u) | b, pr.y - below);
                    break;
                }
                below += c;
            }
        }
        workgroupBarrier();
    }
    let tau = workgroupUniformLoad(&prefix_rank).x;
    var propeller = 0u;
    for (var p = lid; p < cells; p += WG) {
        let f = freq[mo + p];
        propeller += select(0u, 1u, f > 0u && f >= tau);
    }
    atomicAdd(&active_sum[2], propeller);
    workgroupBarrier();
    if (lid == 0u) {
        thr[wid.x] = vec4<u32>(n_active, tau, atomicLoad(&active_sum[2]), atomicLoad(&active_sum[1]));
    }
}
