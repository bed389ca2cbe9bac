// Exclusive prefix sum over `scan_data[scan_src ..][.. scan_len]` into `scan_data[scan_dst ..]`
// (and `start + element` into `scan_data[scan_end ..]` unless that is NO_OUTPUT), in three
// dispatches without any workgroup waiting on another: `scan_reduce` sums each block of TILE
// elements, `scan_top` (one workgroup) scans the at most TILE block sums, `scan_down` scans
// each block from its block's start. It turns the per-cell counts into the cells' starts and
// ends in `sorted`, and the sort's per-(digit, tile) counts into their output positions.
// Every invocation takes ITEMS elements; a lane reads its own elements before it writes them,
// so the output may overlay the input.

@compute @workgroup_size(WG)
fn scan_reduce(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let b = group_index(wid, nwg);
    var s = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        let i = b * TILE + k * WG + lid;
        if (i < pass_params.scan_len) {
            s += scan_data[pass_params.scan_src + i];
        }
    }
    let total = workgroup_inclusive_sum(lid, s);
    if (lid == WG - 1u && b < pass_params.scan_blocks) {
        block_sums[b] = total;
    }
}

@compute @workgroup_size(WG)
fn scan_top(@builtin(local_invocation_index) lid: u32) {
    var mine: array<u32, ITEMS>;
    var s = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        let i = lid * ITEMS + k;
        var v = 0u;
        if (i < pass_params.scan_blocks) {
            v = block_sums[i];
        }
        mine[k] = v;
        s += v;
    }
    var run = workgroup_inclusive_sum(lid, s) - s;
    for (var k = 0u; k < ITEMS; k++) {
        let i = lid * ITEMS + k;
        if (i < pass_params.scan_blocks) {
            block_sums[i] = run;
        }
        run += mine[k];
    }
}

@compute @workgroup_size(WG)
fn scan_down(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let b = group_index(wid, nwg);
    let first = b * TILE + lid * ITEMS;
    var mine: array<u32, ITEMS>;
    var s = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        var v = 0u;
        if (first + k < pass_params.scan_len) {
            v = scan_data[pass_params.scan_src + first + k];
        }
        mine[k] = v;
        s += v;
    }
    var base = 0u;
    if (b < pass_params.scan_blocks) {
        base = block_sums[b];
    }
    var run = base + workgroup_inclusive_sum(lid, s) - s;
    for (var k = 0u; k < ITEMS; k++) {
        let i = first + k;
        if (i < pass_params.scan_len) {
            scan_data[pass_params.scan_dst + i] = run;
            if (pass_params.scan_end != NO_OUTPUT) {
                scan_data[pass_params.scan_end + i] = run + mine[k];
            }
        }
        run += mine[k];
    }
}
