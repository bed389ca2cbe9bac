//! Buffers reused across batches: each slot grows when a batch needs more and is kept
//! otherwise, so a run allocates a handful of times, not once per batch.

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
        Slot {
            label,
            usage,
            buffer: None,
        }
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
