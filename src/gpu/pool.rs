//! The buffers a group uses, reused across groups: each slot grows when a group needs more and
//! is kept otherwise, so a run allocates a handful of times, not once per group.

/// One reusable buffer.
pub struct Slot {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
}

/// Every size is rounded up to this (copy and storage bindings want multiples of 4; 16 also
/// covers `vec4` arrays), and no binding is empty.
const MIN_BYTES: u64 = 16;

pub fn padded(bytes: u64) -> u64 {
    bytes.max(MIN_BYTES).div_ceil(MIN_BYTES) * MIN_BYTES
}

impl Slot {
    pub const fn new(label: &'static str, usage: wgpu::BufferUsages) -> Self {
        Slot { label, usage, buffer: None }
    }

    /// A buffer of at least `bytes` (padded). Grows by half again past the need, up to `cap`
    /// (the device's largest buffer), so a slowly growing batch does not reallocate each time.
    pub fn get(&mut self, device: &wgpu::Device, bytes: u64, cap: u64) -> &wgpu::Buffer {
        let need = padded(bytes);
        if self.buffer.as_ref().is_some_and(|b| b.size() < need) {
            self.buffer = None;
        }
        let (label, usage) = (self.label, self.usage);
        self.buffer.get_or_insert_with(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: padded((need + need / 2).min(cap).max(need)),
                usage,
                mapped_at_creation: false,
            })
        })
    }
}

/// The buffers of the cell sort (`super::stages::cell_sort`), every group's inputs among them.
pub struct SortSlots {
    pub batch: Slot,
    /// One [`super::interface::Pass`] per dispatch that needs its own, [`UNIFORM_STRIDE`] apart.
    pub passes: Slot,
    pub jobs: Slot,
    pub events: Slot,
    pub freq: Slot,
    pub offsets: Slot,
    pub pairs_a: Slot,
    pub pairs_b: Slot,
    pub tile_counts: Slot,
    pub block_sums: Slot,
    pub sorted: Slot,
    pub sort_tiles: Slot,
}

impl SortSlots {
    pub fn new() -> Self {
        use wgpu::BufferUsages as U;
        let input = U::STORAGE | U::COPY_DST;
        let output = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        SortSlots {
            batch: Slot::new("batch", U::UNIFORM | U::COPY_DST),
            passes: Slot::new("passes", U::UNIFORM | U::COPY_DST),
            jobs: Slot::new("jobs", input),
            events: Slot::new("events", input),
            freq: Slot::new("freq", output),
            offsets: Slot::new("offsets", output),
            pairs_a: Slot::new("sort pairs a", output),
            pairs_b: Slot::new("sort pairs b", output),
            tile_counts: Slot::new("sort tile counts", output),
            block_sums: Slot::new("scan block sums", output),
            sorted: Slot::new("sorted", output),
            sort_tiles: Slot::new("sort tiles", input),
        }
    }
}

impl Default for SortSlots {
    fn default() -> Self {
        SortSlots::new()
    }
}

/// Every buffer a group uses, each grown as needed and reused by the next group.
pub struct BufferPool {
    pub sort: SortSlots,
    pub cell_tiles: Slot,
    pub select_state: Slot,
    pub select_hist: Slot,
    pub thr: Slot,
    pub thr_refined: Slot,
    pub hist: Slot,
    pub interval_count: Slot,
    pub intervals: Slot,
    pub intervals_compact: Slot,
    pub too_long: Slot,
    pub labels: Slot,
    pub rotor_base: Slot,
    pub rotor_hist: Slot,
    pub staging: Slot,
    /// Ranged jobs' kept events and take rows.
    pub kept: Slot,
    pub job_takes: Slot,
}

/// Bytes between per-dispatch uniforms (the largest uniform-offset alignment a device may ask for).
pub const UNIFORM_STRIDE: u64 = 256;

impl BufferPool {
    pub fn new() -> Self {
        use wgpu::BufferUsages as U;
        let input = U::STORAGE | U::COPY_DST;
        let output = U::STORAGE | U::COPY_SRC | U::COPY_DST;
        BufferPool {
            sort: SortSlots::new(),
            cell_tiles: Slot::new("cell tiles", input),
            select_state: Slot::new("select state", output),
            select_hist: Slot::new("select histograms", output),
            thr: Slot::new("thr (paper)", output),
            thr_refined: Slot::new("thr (refined)", output),
            hist: Slot::new("hist", output),
            interval_count: Slot::new("interval counts", output),
            intervals: Slot::new("intervals", output),
            intervals_compact: Slot::new("intervals (compacted)", output),
            too_long: Slot::new("too-long flags", output),
            labels: Slot::new("rotor labels", input),
            rotor_base: Slot::new("rotor base", input),
            rotor_hist: Slot::new("rotor hist", output),
            staging: Slot::new("staging", U::MAP_READ | U::COPY_DST),
            kept: Slot::new("kept events", input),
            job_takes: Slot::new("job takes", input),
        }
    }
}

impl Default for BufferPool {
    fn default() -> Self {
        BufferPool::new()
    }
}
