// Shared by the cell walks (`period_hist.wgsl`, `burst_intervals.wgsl`), after `common.wgsl`:
// which piece of which cell an invocation walks, and the walk states the events before a piece
// leave. A cell's events lie at `offsets[c] .. offsets[map_len + c]` of `sorted`, in time and
// file order. `sorted` is cut every WALK_SEGMENT events: the invocation of cell `c` walks the
// cell's first piece (up to the first cut after its start), and invocation `i` of a second
// dispatch (`walk_cuts` set) walks the piece that starts at cut `i + 1` inside a cell.
// So no invocation walks more than WALK_SEGMENT events forward, however long a cell is. The
// state at a piece's start is rebuilt by walking back to the events that set it (the last ON,
// the last bursts): a few events in a real cell (a cell of millions of OFFs without an ON
// would make every cut walk back over them: exact, but long). On a software adapter, whose loops are
// bounded, a walk back of more than `batch.walk_limit` (WALK_LIMIT) events flags its job,
// which the host then runs on the CPU.

struct Piece {
    cell: u32,
    // The job that owns `cell` (0 for an invalid piece).
    job: u32,
    q0: u32,
    q1: u32,
    valid: bool,
}

// The last cell whose events start at or before sorted position `q` (the cell holding `q`).
fn cell_at(q: u32) -> u32 {
    var lo = 0u;
    var hi = batch.map_len;
    while (hi - lo > 1u) {
        let mid = (lo + hi) / 2u;
        if (offsets[mid] <= q) { lo = mid; } else { hi = mid; }
    }
    return lo;
}

// The piece that invocation `i` of the walk's dispatch walks (`valid` false: none).
fn piece_of(i: u32) -> Piece {
    let none = Piece(0u, 0u, 0u, 0u, false);
    if (pass_params.walk_cuts == 0u) {
        if (i >= batch.map_len) {
            return none;
        }
        let start = offsets[i];
        let end = offsets[batch.map_len + i];
        if (start >= end) {
            return none;
        }
        return Piece(i, job_of_cell(i), start, min(end, (start / WALK_SEGMENT + 1u) * WALK_SEGMENT), true);
    }
    if (batch.map_len == 0u) {
        return none;
    }
    let total = offsets[2u * batch.map_len - 1u];
    let cut = (i + 1u) * WALK_SEGMENT;
    if (cut >= total) {
        return none;
    }
    let c = cell_at(cut);
    // A cut at a cell's start is that cell's first piece.
    if (offsets[c] >= cut) {
        return none;
    }
    let end = offsets[batch.map_len + c];
    return Piece(c, job_of_cell(c), cut, min(end, cut + WALK_SEGMENT), true);
}

// Whether cell `c` of job `j` is a propeller cell: counted (`F > 0`) and at or above the
// job's threshold τ in `thr` (the cells that `period_hist` and `burst_intervals` walk).
fn is_propeller_cell(c: u32, j: u32) -> bool {
    let f = freq[c];
    return f != 0u && f >= thr[j].y;
}

// The period walk's state before `q0` in cell `c`: the last ON's time (0: none), whether an
// OFF later than it came since, and whether the walk back stayed within the limit.
struct PeriodState {
    on: u32,
    off_since: bool,
    ok: bool,
}

fn period_state(c: u32, q0: u32) -> PeriodState {
    let start = offsets[c];
    var latest_off = 0u;
    var seen_off = false;
    var q = q0;
    var steps = 0u;
    while (q > start) {
        if (steps == batch.walk_limit) {
            return PeriodState(0u, false, false);
        }
        q -= 1u;
        steps += 1u;
        let e = sorted[q];
        if ((e.y & 1u) == 1u) {
            return PeriodState(e.x, seen_off && latest_off > e.x, true);
        }
        latest_off = max(latest_off, e.x);
        seen_off = true;
    }
    return PeriodState(0u, false, true);
}

// The burst walk's state before `q0` in cell `c`: the open burst's first and last ON (first 0:
// none open), twice the centre of the last closed burst (0: none), and whether the walk back
// stayed within the limit. A burst is a run of ONs; the OFF after it closes it.
struct BurstState {
    first: u32,
    last: u32,
    prev2: u32,
    ok: bool,
}

fn burst_state(c: u32, q0: u32) -> BurstState {
    let start = offsets[c];
    var s = BurstState(0u, 0u, 0u, true);
    var q = q0;
    var steps = 0u;
    // The ONs right before q0 are the open burst.
    while (q > start) {
        if (steps == batch.walk_limit) {
            s.ok = false;
            return s;
        }
        let e = sorted[q - 1u];
        if ((e.y & 1u) == 0u) {
            break;
        }
        if (s.last == 0u) {
            s.last = e.x;
        }
        s.first = e.x;
        q -= 1u;
        steps += 1u;
    }
    // Before them: OFFs (only the first after a burst closed it), then the last closed burst.
    var closed_last = 0u;
    var closed_first = 0u;
    while (q > start) {
        if (steps == batch.walk_limit) {
            s.ok = false;
            return s;
        }
        let e = sorted[q - 1u];
        let on = (e.y & 1u) == 1u;
        if (on) {
            if (closed_last == 0u) {
                closed_last = e.x;
            }
            closed_first = e.x;
        } else if (closed_last != 0u) {
            break;
        }
        q -= 1u;
        steps += 1u;
    }
    if (closed_last != 0u) {
        s.prev2 = closed_first + closed_last;
    }
    return s;
}
