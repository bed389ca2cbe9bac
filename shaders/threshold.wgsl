// Stage 2, mirror of `rpm::cpu::threshold`: `τ = v[⌈pct·|A|/100⌉]`, the nearest-rank
// percentile of each job's active counts, by an exact radix select of four 8-bit rounds, most
// significant first; then `|A|`, `|P|` and `ΣF`. Output per job `vec4(|A|, τ, |P|, ΣF)` (all
// zero when no cell is active) for the paper's percentile in `thr` and, with the refined
// method, for its percentile in `thr_refined`.
//
// The work list `cell_tiles` gives each workgroup TILE cells of one job, so a large box spans
// many workgroups and a batch of small ones keeps as many busy. `threshold_stats` sums `|A|`
// and `ΣF` and takes the largest count per job; per round, `threshold_hist` builds each tile's
// digit histogram in workgroup memory and adds it to its job's, and `threshold_select` (one
// workgroup per job) finds the digit holding the rank with a parallel scan of the 256 bins.
// A round above the job's largest count holds only digit 0: it reads no cell. Round 0 has one
// histogram for both percentiles (no prefix yet); later rounds count each percentile's prefix.
// `|P|` is `|A|` less the values below `τ`, which the select counts as it goes.

var<workgroup> tile_stats: array<atomic<u32>, 3>;
var<workgroup> tile_hist: array<atomic<u32>, 512>;

@compute @workgroup_size(WG)
fn threshold_stats(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = group_index(wid, nwg);
    if (lid < 3u) {
        atomicStore(&tile_stats[lid], 0u);
    }
    workgroupBarrier();
    let live = w < batch.n_cell_tiles;
    var tile = vec2<u32>(0u, 0u);
    if (live) {
        tile = cell_tiles[w];
    }
    let job = jobs[tile.x];
    let cells = job.width * job.height;
    var n_active = 0u;
    var sum = 0u;
    var top = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        let p = tile.y + k * WG + lid;
        if (live && p < cells) {
            let f = freq[job.map_offset + p];
            n_active += select(0u, 1u, f > 0u);
            sum += f;
            top = max(top, f);
        }
    }
    atomicAdd(&tile_stats[0], n_active);
    atomicAdd(&tile_stats[1], sum);
    atomicMax(&tile_stats[2], top);
    workgroupBarrier();
    if (live && lid < 3u) {
        let v = atomicLoad(&tile_stats[lid]);
        let at = tile.x * SELECT_STATE_WORDS + lid;
        if (lid == 2u) {
            atomicMax(&select_state[at], v);
        } else {
            atomicAdd(&select_state[at], v);
        }
    }
}

@compute @workgroup_size(WG)
fn threshold_hist(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = group_index(wid, nwg);
    atomicStore(&tile_hist[lid], 0u);
    atomicStore(&tile_hist[WG + lid], 0u);
    workgroupBarrier();
    let shift = 24u - 8u * pass_params.round;
    var tile = vec2<u32>(0u, 0u);
    if (w < batch.n_cell_tiles) {
        tile = cell_tiles[w];
    }
    let at = tile.x * SELECT_STATE_WORDS;
    let live = w < batch.n_cell_tiles && atomicLoad(&select_state[at]) > 0u && (atomicLoad(&select_state[at + 2u]) >> shift) != 0u;
    let both = batch.refined != 0u && pass_params.round > 0u;
    let prefix_a = atomicLoad(&select_state[at + 4u]);
    let prefix_b = atomicLoad(&select_state[at + 8u]);
    let job = jobs[tile.x];
    let cells = job.width * job.height;
    for (var k = 0u; k < ITEMS; k++) {
        let p = tile.y + k * WG + lid;
        if (live && p < cells) {
            let f = freq[job.map_offset + p];
            if (f > 0u) {
                let d = (f >> shift) & (WG - 1u);
                // `>> 32` would keep every bit: round 0 has no prefix to match.
                let high = select(f >> (shift + 8u), 0u, pass_params.round == 0u);
                if (high == prefix_a) {
                    atomicAdd(&tile_hist[d], 1u);
                }
                if (both && high == prefix_b) {
                    atomicAdd(&tile_hist[WG + d], 1u);
                }
            }
        }
    }
    workgroupBarrier();
    if (live) {
        let base = tile.x * SELECT_HIST_WORDS;
        let a = atomicLoad(&tile_hist[lid]);
        if (a > 0u) {
            atomicAdd(&select_hist[base + lid], a);
        }
        let b = atomicLoad(&tile_hist[WG + lid]);
        if (b > 0u) {
            atomicAdd(&select_hist[base + WG + lid], b);
        }
    }
}

@compute @workgroup_size(WG)
fn threshold_select(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let j = group_index(wid, nwg);
    let live = j < batch.n_jobs;
    let at = j * SELECT_STATE_WORDS;
    var n_active = 0u;
    var sum = 0u;
    var top = 0u;
    if (live) {
        n_active = atomicLoad(&select_state[at]);
        sum = atomicLoad(&select_state[at + 1u]);
        top = atomicLoad(&select_state[at + 2u]);
    }
    let shift = 24u - 8u * pass_params.round;
    let skip = (top >> shift) == 0u;
    let hist_at = j * SELECT_HIST_WORDS;
    for (var s = 0u; s < 2u; s++) {
        let base = at + 4u + 4u * s;
        let pct = select(batch.percentile, batch.percentile_refined, s == 1u);
        var prefix = 0u;
        var rank = 0u;
        var below = 0u;
        if (live) {
            prefix = atomicLoad(&select_state[base]);
            rank = atomicLoad(&select_state[base + 1u]);
            below = atomicLoad(&select_state[base + 2u]);
        }
        if (pass_params.round == 0u) {
            // ⌈pct·|A|/100⌉ without overflow: pct·(100q + r) = 100·pct·q + pct·r.
            let q = n_active / 100u;
            let r = n_active % 100u;
            prefix = 0u;
            rank = max(pct * q + (pct * r + 99u) / 100u, 1u);
            below = 0u;
        }
        var count = 0u;
        if (live && !skip) {
            count = atomicLoad(&select_hist[hist_at + select(s * WG, 0u, pass_params.round == 0u) + lid]);
        }
        let incl = workgroup_inclusive_sum(lid, count);
        let excl = incl - count;
        // Exactly one lane holds the rank: the digit's values are the rank-th and its neighbours.
        let mine = select(excl < rank && rank <= incl, lid == 0u, skip);
        let wanted = s == 0u || batch.refined != 0u;
        if (live && wanted && n_active > 0u && mine) {
            prefix = (prefix << 8u) | lid;
            rank -= excl;
            below += excl;
            atomicStore(&select_state[base], prefix);
            atomicStore(&select_state[base + 1u], rank);
            atomicStore(&select_state[base + 2u], below);
            if (pass_params.round == SELECT_ROUNDS - 1u) {
                let out = vec4<u32>(n_active, prefix, n_active - below, sum);
                if (s == 0u) {
                    thr[j] = out;
                } else {
                    thr_refined[j] = out;
                }
            }
        }
        if (live && wanted && n_active == 0u && lid == 0u && pass_params.round == SELECT_ROUNDS - 1u) {
            if (s == 0u) {
                thr[j] = vec4<u32>(0u);
            } else {
                thr_refined[j] = vec4<u32>(0u);
            }
        }
    }
    // Both percentiles have read the round's bins: clear them for the next round.
    if (live) {
        atomicStore(&select_hist[hist_at + lid], 0u);
        atomicStore(&select_hist[hist_at + WG + lid], 0u);
    }
}
