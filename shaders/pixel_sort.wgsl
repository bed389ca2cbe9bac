// The ordering step, mirror of `rpm::cpu::pixel_sort`: a stable LSD radix sort of each job's
// events keyed on their cell in the job, 8 bits a pass: ⌈bits / 8⌉ passes (at least one) for
// the bits of the largest cell index of a box with events. A job's events arrive in (time, file) order, so the stable sort leaves
// them in (cell, time, file) order: `period_hist` and `burst_intervals` walk one cell's events
// in order with one invocation. Jobs stay apart and in order: the sort's tiles never span two
// jobs, and every job's counts precede the next job's in the scan.
//
// Each pass is reduce-then-scan: `sort_count` counts the digits of each tile of TILE events
// (one workgroup a tile, from the `sort_tiles` work list), the scan turns the counts (per job
// digit-major) into each (job, digit, tile)'s first output position, and `sort_scatter`
// re-reads its tile in event order, WG events at a time, and places each event at its
// position plus its rank among the tile's earlier events of the same digit (lane masks and
// popcounts; the digit's last event of the round advances the digit's base). No workgroup waits on another, whatever the number of jobs.
//
// The first pass reads the event slots (the gaps, which a tile skips, included); every later
// one reads the previous pass's pairs, compacted job after job. The last pass writes
// `sorted`: `vec2(t, (index in job << 1) | polarity)`, the index ordering the refined
// method's intervals as the CPU walk emits them.

var<workgroup> digit_count: array<atomic<u32>, WG>;
// Per digit, 8 words of lane bits (WG / 32).
var<workgroup> lane_masks: array<atomic<u32>, 2048>;
var<workgroup> digit_base: array<u32, WG>;

fn digit_of(key: u32) -> u32 {
    return (key >> pass_params.shift) & (WG - 1u);
}

// What a pass reads for one tile's job: its items `base .. base + count` of the pass's input.
// The first pass reads the job's event slots (gaps included: a ranged job's rejected
// candidates, see `job_take`); every later one reads the pairs the pass before wrote,
// compacted job after job, where the job's items start at its first cell's start and number
// its cells' events (`offsets`). Looked up once per invocation, not once per item.
struct TileInput {
    base: u32,
    count: u32,
}

fn tile_input(t: SortTile) -> TileInput {
    let job = jobs[t.job];
    if (pass_params.first != 0u) {
        return TileInput(job.event_offset, job.event_count);
    }
    let base = offsets[job.map_offset];
    let end = offsets[batch.map_len + job.map_offset + job.width * job.height - 1u];
    return TileInput(base, end - base);
}

// The tile's `k`-th item as (cell in job, slot in `events`), or `valid` false: past the job's
// items, or a gap.
struct Item {
    pair: vec2<u32>,
    valid: bool,
}

fn item(t: SortTile, input: TileInput, k: u32) -> Item {
    let i = t.first + k;
    if (i >= input.count) {
        return Item(vec2<u32>(0u, 0u), false);
    }
    let at = input.base + i;
    if (pass_params.first != 0u) {
        let e = events[at];
        return Item(vec2<u32>(e.y >> 1u, at), e.y != GAP_PIXEL);
    }
    return Item(pairs_in[at], true);
}

// Where the tile's count of `digit` lives in `tile_counts`.
fn count_index(t: SortTile, tile: u32, digit: u32) -> u32 {
    return WG * t.job_first_tile + digit * t.job_tiles + (tile - t.job_first_tile);
}

@compute @workgroup_size(WG)
fn sort_count(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let tile = group_index(wid, nwg);
    let live = tile < pass_params.n_tiles;
    atomicStore(&digit_count[lid], 0u);
    workgroupBarrier();
    var t = SortTile();
    var input = TileInput(0u, 0u);
    if (live) {
        t = sort_tiles[tile];
        input = tile_input(t);
    }
    for (var k = 0u; k < ITEMS; k++) {
        var it = Item(vec2<u32>(0u, 0u), false);
        if (live) {
            it = item(t, input, k * WG + lid);
        }
        if (it.valid) {
            atomicAdd(&digit_count[digit_of(it.pair.x)], 1u);
        }
    }
    workgroupBarrier();
    if (live) {
        tile_counts[count_index(t, tile, lid)] = atomicLoad(&digit_count[lid]);
    }
}

fn emit(t: SortTile, p: vec2<u32>, pos: u32) {
    if (pass_params.last == 0u) {
        pairs_out[pos] = p;
        return;
    }
    let e = events[p.y];
    sorted[pos] = vec2<u32>(e.x, ((p.y - jobs[t.job].event_offset) << 1u) | (e.y & 1u));
}

@compute @workgroup_size(WG)
fn sort_scatter(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let tile = group_index(wid, nwg);
    let live = tile < pass_params.n_tiles;
    var t = SortTile();
    var input = TileInput(0u, 0u);
    if (live) {
        t = sort_tiles[tile];
        input = tile_input(t);
        digit_base[lid] = tile_counts[count_index(t, tile, lid)];
    }
    for (var w = 0u; w < 8u; w++) {
        atomicStore(&lane_masks[lid * 8u + w], 0u);
    }
    workgroupBarrier();
    let word = lid >> 5u;
    let bit = 1u << (lid & 31u);
    for (var k = 0u; k < ITEMS; k++) {
        var it = Item(vec2<u32>(0u, 0u), false);
        if (live) {
            it = item(t, input, k * WG + lid);
        }
        let valid = it.valid;
        let d = digit_of(it.pair.x);
        if (valid) {
            atomicOr(&lane_masks[d * 8u + word], bit);
        }
        workgroupBarrier();
        var rank = 0u;
        var last = false;
        if (valid) {
            let mine = atomicLoad(&lane_masks[d * 8u + word]);
            rank = countOneBits(mine & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&lane_masks[d * 8u + w]));
            }
            // The digit's last event in this round moves the digit's base past the round.
            last = (mine & ~(bit | (bit - 1u))) == 0u;
            for (var w = word + 1u; w < 8u && last; w++) {
                last = atomicLoad(&lane_masks[d * 8u + w]) == 0u;
            }
            emit(t, it.pair, digit_base[d] + rank);
        }
        workgroupBarrier();
        if (valid) {
            // Every lane of a word clears it: together they clear every word set this round.
            atomicStore(&lane_masks[d * 8u + word], 0u);
            if (last) {
                digit_base[d] += rank + 1u;
            }
        }
        workgroupBarrier();
    }
}
